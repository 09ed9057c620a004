"""A test VTN for OpenADR 3 on loopback: aiohttp in a thread of the test process (own loop).

Written from the OpenADR 3.1 OpenAPI specification, independently of the VEN's models: the
endpoints the VEN uses (``/auth/server``, ``/auth/token``, ``/programs``, ``/events``,
``/reports``, ``/subscriptions``), bearer tokens that expire after ``token_s`` seconds (401
afterwards, as a real authorization server's would), the spec's required fields checked on
every report and subscription it receives (400 with a problem otherwise), pagination, and
webhook notifications to every subscription when the test (playing the utility's business
logic) creates, updates or deletes an event.  The test stops and restarts it (same object,
same state) to play an outage.
"""

from __future__ import annotations

import asyncio
import itertools
import re
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

import aiohttp
from aiohttp import web

CLIENT_ID, CLIENT_SECRET = "campus-ven", "s3cret-of-the-campus"
OBJECT_ID = re.compile(r"^[a-zA-Z0-9_-]{1,128}$")
DURATION = re.compile(r"^(-?)P(?=\d|T\d)(?:(\d+)Y)?(?:(\d+)M)?(?:(\d+)([DW]))?"
                      r"(?:T(?:(\d+)H)?(?:(\d+)M)?(?:(\d+(?:\.\d+)?)S)?)?$")


def stamp(unix_s: float) -> str:
    return datetime.fromtimestamp(unix_s, UTC).isoformat().replace("+00:00", "Z")


def problem(status: int, title: str, detail: str = "") -> web.Response:
    return web.json_response({"type": "about:blank", "title": title, "status": status,
                              "detail": detail}, status=status)


def _string(value: Any, where: str, low: int = 1, high: int = 128) -> list[str]:
    if not isinstance(value, str) or not low <= len(value) <= high:
        return [f"{where}: a string of {low} to {high} characters"]
    return []


def _period(period: Any, where: str) -> list[str]:
    if period is None:
        return []
    if not isinstance(period, dict):
        return [f"{where}: an object"]
    errors = []
    if "start" in period:
        try:
            datetime.fromisoformat(str(period["start"]).replace("Z", "+00:00"))
        except ValueError:
            errors.append(f"{where}.start: RFC 3339 date-time")
    if "duration" in period and not DURATION.match(str(period["duration"])):
        errors.append(f"{where}.duration: ISO 8601 duration")
    return errors


def _intervals(intervals: Any, where: str) -> list[str]:
    if not isinstance(intervals, list):
        return [f"{where}: an array"]
    errors = []
    for k, interval in enumerate(intervals):
        at = f"{where}[{k}]"
        if not isinstance(interval, dict) or not isinstance(interval.get("id"), int):
            errors.append(f"{at}.id: required integer")
            continue
        errors += _period(interval.get("intervalPeriod"), f"{at}.intervalPeriod")
        payloads = interval.get("payloads")
        if not isinstance(payloads, list):
            errors.append(f"{at}.payloads: required array")
            continue
        for j, values in enumerate(payloads):
            if not isinstance(values, dict) or not isinstance(values.get("values"), list):
                errors.append(f"{at}.payloads[{j}]: type and values required")
            else:
                errors += _string(values.get("type"), f"{at}.payloads[{j}].type")
    return errors


def report_errors(body: Any) -> list[str]:
    """``reportRequest`` of the specification: what is required, and its types."""
    if not isinstance(body, dict):
        return ["body: an object"]
    errors = []
    if not OBJECT_ID.match(str(body.get("eventID", ""))):
        errors.append("eventID: required objectID")
    errors += _string(body.get("clientName"), "clientName")
    for k, d in enumerate(body.get("payloadDescriptors") or []):
        if not isinstance(d, dict) or d.get("objectType") != "REPORT_PAYLOAD_DESCRIPTOR":
            errors.append(f"payloadDescriptors[{k}].objectType: REPORT_PAYLOAD_DESCRIPTOR")
        else:
            errors += _string(d.get("payloadType"), f"payloadDescriptors[{k}].payloadType")
    resources = body.get("resources")
    if not isinstance(resources, list):
        return [*errors, "resources: required array"]
    for k, resource in enumerate(resources):
        if not isinstance(resource, dict):
            errors.append(f"resources[{k}]: an object")
            continue
        errors += _string(resource.get("resourceName"), f"resources[{k}].resourceName")
        errors += _period(resource.get("intervalPeriod"), f"resources[{k}].intervalPeriod")
        errors += _intervals(resource.get("intervals"), f"resources[{k}].intervals")
    return errors


def subscription_errors(body: Any) -> list[str]:
    if not isinstance(body, dict):
        return ["body: an object"]
    errors = _string(body.get("clientName"), "clientName")
    operations = body.get("objectOperations")
    if not isinstance(operations, list) or not operations:
        return [*errors, "objectOperations: required array"]
    for k, op in enumerate(operations):
        if not isinstance(op, dict) or not op.get("callbackUrl") or not set(
                op.get("operations") or ["?"]) <= {"READ", "CREATE", "UPDATE", "DELETE"} or \
                not set(op.get("objects") or ["?"]) <= {"PROGRAM", "EVENT", "REPORT",
                                                       "SUBSCRIPTION", "VEN", "RESOURCE"}:
            errors.append(f"objectOperations[{k}]: objects, operations, callbackUrl")
    return errors


class TestVtn3:
    __test__ = False  # a helper, not a test class

    def __init__(self, port: int, token_s: int = 3, announced_s: int | None = None) -> None:
        """Tokens die after ``token_s``; the VEN is told ``announced_s`` (default the same):
        a longer announcement makes the VEN learn of the expiry from a 401."""
        self.port, self.token_s = port, token_s
        self.announced_s = token_s if announced_s is None else announced_s
        self.url = f"http://127.0.0.1:{port}/openadr3/3.1.1"
        self.programs: dict[str, dict[str, Any]] = {}
        self.events: dict[str, dict[str, Any]] = {}
        self.created: dict[str, float] = {}  # event id → wall time it was published
        self.reports: list[tuple[float, dict[str, Any]]] = []  # arrived, body
        self.rejected_reports: list[tuple[list[str], dict[str, Any]]] = []
        self.subscriptions: dict[str, dict[str, Any]] = {}
        self.notified: list[tuple[float, str, str]] = []  # wall, operation, event id
        self.tokens: dict[str, float] = {}  # token → monotonic expiry
        self.grants = 0
        self.expired_401 = 0  # requests refused because their token had expired
        self.ids = itertools.count(1)
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()
        self._runner: web.AppRunner | None = None

    # the server ----------------------------------------------------------------------
    def app(self) -> web.Application:
        app = web.Application()
        base = "/openadr3/3.1.1"
        app.router.add_get(f"{base}/auth/server", self._auth_server)
        app.router.add_post(f"{base}/auth/token", self._token)
        app.router.add_get(f"{base}/programs", self._list(lambda: self.programs))
        app.router.add_get(f"{base}/events", self._list(lambda: self.events))
        app.router.add_post(f"{base}/reports", self._report)
        app.router.add_post(f"{base}/subscriptions", self._subscribe)
        app.router.add_delete(f"{base}/subscriptions/{{id}}", self._unsubscribe)
        return app

    async def _auth_server(self, request: web.Request) -> web.Response:
        return web.json_response({"tokenURL": f"{self.url}/auth/token"})

    async def _token(self, request: web.Request) -> web.Response:
        form = await request.post()
        if form.get("grant_type") != "client_credentials":
            return web.json_response({"error": "unsupported_grant_type"}, status=400)
        if form.get("client_id") != CLIENT_ID or form.get("client_secret") != CLIENT_SECRET:
            return web.json_response({"error": "invalid_client"}, status=401)
        token = f"tok-{next(self.ids)}-{time.monotonic():.3f}"
        self.tokens[token] = time.monotonic() + self.token_s
        self.grants += 1
        return web.json_response({"access_token": token, "token_type": "Bearer",
                                  "expires_in": self.announced_s})

    def _authorized(self, request: web.Request) -> web.Response | None:
        given = request.headers.get("Authorization", "")
        token = given.removeprefix("Bearer ")
        expiry = self.tokens.get(token)
        if expiry is None:
            return problem(401, "Unauthorized", "unknown token")
        if time.monotonic() > expiry:
            self.expired_401 += 1
            return problem(401, "Unauthorized", "token expired")
        return None

    def _list(self, objects: Callable[[], dict[str, dict[str, Any]]]) -> Any:
        async def handle(request: web.Request) -> web.Response:
            refused = self._authorized(request)
            if refused is not None:
                return refused
            skip, limit = int(request.query.get("skip", 0)), int(request.query.get("limit", 50))
            if limit > 50 or skip < 0:
                return problem(400, "Bad Request", "limit at most 50")
            chosen = [o for o in objects().values() if "programID" not in request.query
                      or o.get("programID") == request.query["programID"]]
            return web.json_response(chosen[skip:skip + limit])
        return handle

    async def _report(self, request: web.Request) -> web.Response:
        refused = self._authorized(request)
        if refused is not None:
            return refused
        body = await request.json()
        errors = report_errors(body)
        if not errors and body["eventID"] not in self.events:
            errors = [f"eventID: no event {body['eventID']}"]
        if errors:
            self.rejected_reports.append((errors, body))
            return problem(400, "Bad Request", "; ".join(errors))
        self.reports.append((time.time(), body))
        made = {**body, "id": f"report-{next(self.ids)}", "objectType": "REPORT",
                "clientID": CLIENT_ID, "createdDateTime": stamp(time.time()),
                "modificationDateTime": stamp(time.time())}
        return web.json_response(made, status=201)

    async def _subscribe(self, request: web.Request) -> web.Response:
        refused = self._authorized(request)
        if refused is not None:
            return refused
        body = await request.json()
        errors = subscription_errors(body)
        if errors:
            return problem(400, "Bad Request", "; ".join(errors))
        made = {**body, "id": f"sub-{next(self.ids)}", "objectType": "SUBSCRIPTION",
                "clientID": CLIENT_ID}
        self.subscriptions[made["id"]] = made
        return web.json_response(made, status=201)

    async def _unsubscribe(self, request: web.Request) -> web.Response:
        refused = self._authorized(request)
        if refused is not None:
            return refused
        gone = self.subscriptions.pop(request.match_info["id"], None)
        return problem(404, "Not Found") if gone is None else web.json_response(gone)

    async def _notify(self, operation: str, event: dict[str, Any]) -> None:
        async with aiohttp.ClientSession() as session:
            for sub in list(self.subscriptions.values()):
                for op in sub["objectOperations"]:
                    if "EVENT" in op["objects"] and operation in op["operations"]:
                        headers = {"Authorization": f"Bearer {op.get('bearerToken')}"}
                        note = {"objectType": "EVENT", "operation": operation, "object": event}
                        try:
                            async with session.post(op["callbackUrl"], json=note,
                                                    headers=headers) as reply:
                                if reply.status == 200:
                                    self.notified.append((time.time(), operation, event["id"]))
                        except aiohttp.ClientError:
                            pass

    # what the test does ----------------------------------------------------------------
    def call(self, coroutine: Any, *args: Any) -> Any:
        return asyncio.run_coroutine_threadsafe(coroutine(*args), self.loop).result(20)

    def start(self) -> None:
        async def start() -> None:
            self._runner = web.AppRunner(self.app(), access_log=None)
            await self._runner.setup()
            await web.TCPSite(self._runner, "127.0.0.1", self.port).start()
        self.call(start)

    def stop(self) -> None:
        async def stop() -> None:
            if self._runner is not None:
                await self._runner.cleanup()
                self._runner = None
        self.call(stop)

    def close(self) -> None:
        self.stop()
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5)

    def add_program(self, name: str, **fields: Any) -> str:
        program_id = f"program-{next(self.ids)}"
        now = stamp(time.time())
        self.programs[program_id] = {"id": program_id, "objectType": "PROGRAM",
                                     "createdDateTime": now, "modificationDateTime": now,
                                     "programName": name, **fields}
        return program_id

    def add_event(self, program_id: str, **fields: Any) -> str:
        event_id = f"event-{next(self.ids)}"
        now = stamp(time.time())
        event = {"id": event_id, "objectType": "EVENT", "createdDateTime": now,
                 "modificationDateTime": now, "programID": program_id, **fields}

        async def publish() -> None:
            self.events[event_id] = event
            self.created[event_id] = time.time()
            await self._notify("CREATE", event)
        self.call(publish)
        return event_id

    def update_event(self, event_id: str, **fields: Any) -> None:
        async def update() -> None:
            event = {**self.events[event_id], **fields,
                     "modificationDateTime": stamp(time.time())}
            self.events[event_id] = event
            await self._notify("UPDATE", event)
        self.call(update)

    def delete_event(self, event_id: str) -> None:
        async def delete() -> None:
            await self._notify("DELETE", self.events.pop(event_id))
        self.call(delete)

    def revoke_tokens(self) -> None:
        """Forget every token issued (an authorization server's restart): the next request
        is refused with 401."""
        async def revoke() -> None:
            self.tokens.clear()
        self.call(revoke)

    def reports_of(self, event_id: str, payload_type: str) -> list[tuple[float,
                                                                          dict[str, Any]]]:
        return [(t, r) for t, r in self.reports if r["eventID"] == event_id and any(
            d.get("payloadType") == payload_type for d in r.get("payloadDescriptors") or [])]
