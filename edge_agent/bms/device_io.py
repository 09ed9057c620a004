"""The asyncio event loop a BMS plant's protocol clients run on, and their one error type.

The agent's control loop is synchronous; bacpypes3 and pymodbus are asyncio.  A
:class:`DeviceLoop` runs one event loop in a daemon thread owned by the plant; the control loop
submits a coroutine and waits for it at most a bounded time (``run``), so a dead or slow
device can never stall a tick for longer than that bound: on expiry the coroutine is
cancelled and :class:`DeviceError` ("timeout") raised.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import threading
from collections.abc import Coroutine
from typing import Any, TypeVar

T = TypeVar("T")


class DeviceError(Exception):
    """A read or write that did not succeed; ``reason`` is the short fault name published in
    the building's state: ``timeout``, ``unreachable``, ``device-error``, ``bad-value``."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


class DeviceLoop:
    """One asyncio loop in a daemon thread; ``run`` waits a bounded time for a coroutine."""

    def __init__(self, name: str = "bms-io") -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, name=name, daemon=True)
        self._thread.start()

    def run(self, coroutine: Coroutine[Any, Any, T], timeout_s: float) -> T:
        future = asyncio.run_coroutine_threadsafe(coroutine, self.loop)
        try:
            return future.result(timeout_s)
        except concurrent.futures.TimeoutError:
            future.cancel()
            raise DeviceError("timeout", f"no answer within {timeout_s:g} s") from None

    def close(self, timeout_s: float = 2.0) -> None:
        if self.loop.is_closed():
            return
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(timeout_s)
        if not self._thread.is_alive():
            self.loop.close()
