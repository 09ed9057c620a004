"""A screenshot of the Rerun dashboard during Scenario B, taken by a real viewer on this host.

    python tests/benchmarks/screenshot_dashboard.py     # → docs/dashboard-scenario-b.png
    python tests/benchmarks/screenshot_dashboard.py --wait 60 --out /tmp/shot.png

1. simulates Scenario B (meter-campus mode) and writes it with the console's blueprint
   (``leader_console.simulation.recording.write_simulation_rrd``);
2. serves it with Rerun's web viewer on 127.0.0.1 (``rerun FILE --serve-web``, free ports);
3. opens the viewer in headless Chromium (software WebGL), driven over the DevTools protocol on
   a pipe (``--remote-debugging-pipe``: no extra Python package), waits until the page has
   rendered the plots (two consecutive screenshots alike, after a minimum wait), and saves the
   PNG.

``--virtual-time-budget`` does not work here: loading the viewer's wasm takes real time, which a
virtual-time budget skips over, so the page is captured before it has drawn anything.
The native viewer's ``--headless --screenshot-to`` panics on this host ("Failed to get render
context", llvmpipe GL; no Vulkan adapter).  Every process is started here and stopped by PID.
"""

from __future__ import annotations

import argparse
import base64
import datetime as dt
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from edge_agent.config.campus import load_campus
from edge_agent.core.schedule import SCENARIOS
from edge_agent.net.session import free_port, port_open
from leader_console.simulation.recording import rerun_executable, write_simulation_rrd
from leader_console.simulation.simulate import Campus, SimulationOptions, simulate

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_OUT = ROOT / "docs" / "dashboard-scenario-b.png"
WIDTH, HEIGHT = 1600, 1000



class DevTools:
    """Chrome DevTools protocol over ``--remote-debugging-pipe`` (fd 3 in, fd 4 out, NUL-framed)."""

    def __init__(self, chromium: str, profile: Path) -> None:
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        # the child's fd 3 reads commands and fd 4 writes replies
        self.proc = subprocess.Popen(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu",
             "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--no-first-run", "--no-default-browser-check", f"--user-data-dir={profile}",
             f"--window-size={WIDTH},{HEIGHT}", "--remote-debugging-pipe", "about:blank"],
            pass_fds=(3, 4), preexec_fn=lambda: self._child_fds(to_browser_r, from_browser_w),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._next_id = 0
        self._buffer = b""
        self.session: str | None = None

    @staticmethod
    def _child_fds(read_fd: int, write_fd: int) -> None:
        high_read = fcntl.fcntl(read_fd, fcntl.F_DUPFD, 10)  # out of the way of 3 and 4
        high_write = fcntl.fcntl(write_fd, fcntl.F_DUPFD, 10)
        os.dup2(high_read, 3)
        os.dup2(high_write, 4)

    def call(self, method: str, timeout: float = 30.0, **params: Any) -> dict[str, Any]:
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params}
        if self.session is not None and not method.startswith("Target."):
            message["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            while b"\0" in self._buffer:
                raw, self._buffer = self._buffer.split(b"\0", 1)
                reply = json.loads(raw)
                if reply.get("id") == self._next_id:
                    if "error" in reply:
                        raise RuntimeError(f"{method}: {reply['error']}")
                    return dict(reply.get("result", {}))
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe")
            self._buffer += chunk
        raise TimeoutError(method)

    def open(self, url: str) -> None:
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target,
                                 flatten=True)["sessionId"]
        self.call("Emulation.setDeviceMetricsOverride", width=WIDTH, height=HEIGHT,
                  deviceScaleFactor=1, mobile=False)
        self.call("Page.enable")
        self.call("Page.navigate", url=url)

    def screenshot(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        os.close(self._to_browser)
        os.close(self._from_browser)


def serve_web(rrd: Path, grpc_port: int, web_port: int) -> subprocess.Popen[bytes]:
    env = {k: v for k, v in os.environ.items() if k != "RERUN"}
    env.update(RERUN_ANALYTICS="0", RERUN_APP_ONLY="true")
    proc = subprocess.Popen(
        [rerun_executable(), str(rrd), "--serve-web", "--bind", "127.0.0.1",
         "--port", str(grpc_port), "--web-viewer-port", str(web_port)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 20
    while not (port_open("127.0.0.1", web_port) and port_open("127.0.0.1", grpc_port)):
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError("the Rerun web viewer did not start")
        time.sleep(0.1)
    return proc


def stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--rrd", type=Path, default=None, help="keep the recording here")
    parser.add_argument("--wait", type=float, default=90.0, help="give up after this many s")
    parser.add_argument("--min-wait", type=float, default=15.0,
                        help="never capture before this many s (the wasm takes time to load)")
    args = parser.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("needs chromium (apt-get install -y chromium)", file=sys.stderr)
        return 2

    with tempfile.TemporaryDirectory(prefix="dashboard-shot-") as tmp:
        work = Path(tmp)
        rrd = args.rrd or work / "scenario-b.rrd"
        campus = Campus.from_config(load_campus())
        result = simulate(campus, SCENARIOS["B"].on(campus.calendar, dt.date(2026, 7, 15)),
                          SimulationOptions(mode="meter-campus"))
        write_simulation_rrd(result, rrd, scenario="B")
        print(f"recording: {rrd} ({rrd.stat().st_size / 1e6:.1f} MB)")
        grpc_port, web_port = free_port(), free_port()
        viewer = serve_web(rrd, grpc_port, web_port)
        browser: DevTools | None = None
        try:
            proxy = f"rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy"
            url = f"http://127.0.0.1:{web_port}/?url={proxy}&renderer=webgl"
            print(f"web viewer: {url}")
            browser = DevTools(chromium, work / "profile")
            browser.open(url)
            started = time.monotonic()
            previous = b""
            shot = b""
            while time.monotonic() - started < args.wait:
                time.sleep(5.0)
                shot = browser.screenshot()
                elapsed = time.monotonic() - started
                print(f"  {elapsed:5.1f} s: screenshot {len(shot) / 1e3:.0f} kB")
                if elapsed >= args.min_wait and shot == previous:
                    break
                previous = shot
        finally:
            if browser is not None:
                browser.close()
            stop(viewer)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_bytes(shot)
    print(f"saved {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
