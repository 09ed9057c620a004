"""The VEN's webhook: where a VTN that offers subscriptions posts its notifications.

``--webhook-listen HOST:PORT`` is where it listens, ``--webhook-url URL`` the address the VTN
is given in the subscription (behind a reverse proxy they differ).  The subscription gives the
VTN a bearer token made at start; a notification without it is refused (401).  A notification
is only a hint: the VEN polls at once and takes what the VTN says then, so a lost, repeated
or forged-but-authenticated notification changes nothing a poll would not.
"""

from __future__ import annotations

import hmac
import logging
from collections.abc import Callable

from aiohttp import web
from pydantic import ValidationError

from leader_console.openadr.v3.models import Notification

log = logging.getLogger("leader_console.openadr.service")


class Webhook:
    def __init__(self, host: str, port: int, path: str, bearer: str,
                 on_notification: Callable[[Notification], None]) -> None:
        self.host, self.port, self.path, self.bearer = host, port, path or "/", bearer
        self.on_notification = on_notification
        self.received = 0
        self.rejected = 0
        self._runner: web.AppRunner | None = None

    async def start(self) -> None:
        app = web.Application()
        app.router.add_post(self.path, self.handle)
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        await web.TCPSite(self._runner, self.host, self.port).start()
        log.info("webhook listening on %s:%d%s", self.host, self.port, self.path)

    async def stop(self) -> None:
        if self._runner is not None:
            await self._runner.cleanup()

    async def handle(self, request: web.Request) -> web.Response:
        given = request.headers.get("Authorization", "")
        if not hmac.compare_digest(given.encode(), f"Bearer {self.bearer}".encode()):
            self.rejected += 1
            return web.json_response({"title": "Unauthorized"}, status=401)
        try:
            notification = Notification.model_validate(await request.json())
        except (ValidationError, ValueError):
            self.rejected += 1
            return web.json_response({"title": "Bad Request"}, status=400)
        self.received += 1
        self.on_notification(notification)
        return web.json_response({}, status=200)
