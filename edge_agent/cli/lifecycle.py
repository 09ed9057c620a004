"""The lifecycle of every long-running program: logging, stop signals, systemd, the runner.

- :func:`setup_logging`: one line per record on stderr, ``[name] HH:MM:SS LEVEL message``.
- :func:`install_stop_handlers`: SIGTERM and SIGINT set an event the program's loop watches,
  so it winds down cleanly (flushes, drops its liveliness token, closes its session).
- :class:`Notifier`: systemd's notification protocol (``sd_notify(3)``) in the standard
  library: ``READY=1`` once the session is open, ``WATCHDOG=1`` after every tick (a unit with
  ``WatchdogSec=`` restarts a hung loop, not only a dead process), ``STOPPING=1`` at the end;
  a no-op outside systemd (no ``$NOTIFY_SOCKET``).
- :func:`run_service`: the one runner of the agent, the campus meter and the router.
- :func:`serve_metrics`: ``--metrics``, the Prometheus endpoint, closed with the rest.
- :func:`stop_by_pid`: how a launcher or a test stops the children it started.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from types import FrameType
from typing import TYPE_CHECKING

from edge_agent.cli.exit_codes import EXIT_OK, EXIT_RUNTIME

if TYPE_CHECKING:
    from edge_agent.net.metrics import MetricsServer


def setup_logging(name: str, level: str) -> logging.Logger:
    """Every record on stderr as ``[name] HH:MM:SS LEVEL message``; the program's logger."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"[{name}] %(asctime)s %(levelname)s %(message)s",
                                           "%H:%M:%S"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    return logging.getLogger(f"edge_agent.{name}")


def install_stop_handlers(stop: threading.Event) -> threading.Event:
    """SIGTERM or SIGINT set ``stop`` (returned), so the process winds down cleanly."""
    def handler(signum: int, _frame: FrameType | None) -> None:
        stop.set()
    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop


def socket_address(name: str) -> str | bytes:
    """``$NOTIFY_SOCKET`` as an ``AF_UNIX`` address (``@name``: abstract, ``\\0name``)."""
    if name.startswith("@"):
        return b"\0" + name[1:].encode()
    return name


@dataclass
class Notifier:
    """Notifications to the service manager; a no-op without ``$NOTIFY_SOCKET``."""

    address: str | bytes | None = None
    # WATCHDOG_USEC of the unit (None: no watchdog configured for this process)
    watchdog_s: float | None = None
    sent: list[str] = field(default_factory=list)
    _last_watchdog: float = -1.0

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None) -> Notifier:
        env = dict(os.environ if environ is None else environ)
        name = env.get("NOTIFY_SOCKET")
        watchdog_s = None
        usec, pid = env.get("WATCHDOG_USEC"), env.get("WATCHDOG_PID")
        if usec and (pid is None or pid == str(os.getpid())):
            try:
                watchdog_s = int(usec) / 1e6
            except ValueError:
                watchdog_s = None
        return cls(address=socket_address(name) if name else None, watchdog_s=watchdog_s)

    @property
    def enabled(self) -> bool:
        return self.address is not None

    def notify(self, *assignments: str) -> bool:
        """Send ``KEY=VALUE`` lines as one datagram; False when there is no socket or the send
        fails (the service must never stop because its manager does not listen)."""
        if self.address is None:
            return False
        message = "\n".join(assignments)
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
                sock.sendto(message.encode(), self.address)
        except OSError:
            return False
        self.sent.append(message)
        del self.sent[:-16]  # the last few, for tests and logs
        return True

    def ready(self, status: str | None = None) -> bool:
        return self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def watchdog(self) -> bool:
        """``WATCHDOG=1``; at most one per tenth of the watchdog interval (a fast-clock run
        ticks many times a second)."""
        now = time.monotonic()
        if self.watchdog_s is not None and now - self._last_watchdog < self.watchdog_s / 10:
            return False
        self._last_watchdog = now
        return self.notify("WATCHDOG=1")

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def stopping(self) -> bool:
        return self.notify("STOPPING=1")


Body = Callable[[Notifier, ExitStack], None]


def run_service(log: logging.Logger, body: Body) -> int:
    """Run a long-running program's ``body(notifier, resources)`` and return its exit code.

    ``body`` opens what it needs (a session, a dashboard, a history) and registers each one's
    closing on ``resources``; it returns when done or stopped.  Whatever happens, systemd is
    told ``STOPPING=1`` first, then everything is closed in reverse order and "stopped" is
    logged.  A RuntimeError (a session that cannot be opened, a BMS that does not answer)
    ends the program with one log line and exit code 1, never a traceback.
    """
    notifier = Notifier.from_env()  # systemd Type=notify + WatchdogSec; a no-op elsewhere
    try:
        with ExitStack() as resources:
            try:
                body(notifier, resources)
                return EXIT_OK
            except RuntimeError as exc:
                log.error("%s", exc)
                return EXIT_RUNTIME
            finally:
                notifier.stopping()
    finally:
        log.info("stopped")


def serve_metrics(endpoint: tuple[str, int] | None, campus: str, process: str,
                  resources: ExitStack, log: logging.Logger) -> MetricsServer | None:
    """The process's Prometheus endpoint (``--metrics``; None without it), closed on exit; a
    port in use is a RuntimeError (one line, exit 1)."""
    if endpoint is None:
        return None
    # measured lazy import: prometheus-client costs a process ~0.15 s and ~12 MB
    from edge_agent.net.metrics import MetricsServer
    try:
        server = MetricsServer(endpoint, campus, process)
    except OSError as exc:
        raise RuntimeError(f"--metrics {endpoint[0]}:{endpoint[1]}: {exc.strerror or exc}"
                           ) from None
    resources.callback(server.close)
    log.info("metrics on http://%s:%d/metrics", endpoint[0], server.port)
    return server


def stop_by_pid(children: Sequence[tuple[str, subprocess.Popen[bytes]]], grace_s: float = 3.0,
                on_kill: Callable[[str, int], None] | None = None) -> None:
    """SIGTERM every child still running (last started first), wait up to ``grace_s`` in all,
    then SIGKILL what is left; ``on_kill(name, pid)`` is told about each one killed."""
    for _, process in reversed(children):
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for name, process in children:
        try:
            process.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            if on_kill is not None:
                on_kill(name, process.pid)
            process.kill()
            process.wait()
