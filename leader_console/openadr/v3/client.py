"""The OpenADR 3 REST client of the VEN (aiohttp): programs, events, reports, subscriptions.

Every request carries the bearer token (:mod:`leader_console.openadr.v3.auth`); a 401 drops
the token and the request is made once more with a new one, so an expired or revoked token
costs one round trip, never a report.  Lists are read page by page (``skip``/``limit``, at
most 50 a page per the specification).  :attr:`V3Client.last_error` tells an unreachable VTN
(``unreachable: …``: try again) from one that refused (``refused: …``: the VTN's problem
title and detail), as the 2.0b client does, so the outbox treats both VENs alike.
"""

from __future__ import annotations

import logging
import ssl
from typing import Any

import aiohttp

from leader_console.openadr.store import EventRow, Response
from leader_console.openadr.v3.auth import TokenError, TokenSource, http_error
from leader_console.openadr.v3.reports import answer_report

log = logging.getLogger("leader_console.openadr.service")
PAGE = 50
REQUEST_TIMEOUT_S = 15.0


class V3Client:
    def __init__(self, vtn_url: str, tokens: TokenSource, client_name: str, resource: str,
                 ssl_context: ssl.SSLContext | None = None) -> None:
        """``client_name``: the reports' ``clientName``; ``resource``: their resource (the
        campus main meter, one resource)."""
        self.vtn_url = vtn_url.rstrip("/")
        self.tokens, self.client_name, self.resource = tokens, client_name, resource
        self.ssl_context = ssl_context
        self.session: aiohttp.ClientSession | None = None
        self.last_error: str | None = None
        self.refused_tokens = 0  # 401s answered with a new token

    async def open(self) -> aiohttp.ClientSession:
        if self.session is None:
            self.session = aiohttp.ClientSession(
                timeout=aiohttp.ClientTimeout(total=REQUEST_TIMEOUT_S),
                connector=aiohttp.TCPConnector(ssl=self.ssl_context or True))
        return self.session

    async def close(self) -> None:
        if self.session is not None:
            await self.session.close()
            self.session = None

    async def request(self, method: str, path: str, *, params: dict[str, Any] | None = None,
                      body: dict[str, Any] | None = None) -> Any:
        """The JSON answer, or None with :attr:`last_error` set."""
        session = await self.open()
        for attempt in (1, 2):
            try:
                token = await self.tokens.token(session)
                async with session.request(method, f"{self.vtn_url}{path}", params=params,
                                           json=body, headers={
                                               "Authorization": f"Bearer {token}"}) as reply:
                    if reply.status == 401 and attempt == 1:
                        self.tokens.invalidate()
                        self.refused_tokens += 1
                        log.info("VTN refused the token on %s %s: fetching a new one", method,
                                 path)
                        continue
                    if reply.status >= 400:
                        self.last_error = f"refused: HTTP {reply.status} from {method} " \
                            f"{path}: {await self._problem(reply)}"
                        return None
                    self.last_error = None
                    return await reply.json() if reply.content_length != 0 else {}
            except TokenError as exc:
                self.last_error = str(exc)
                return None
            except (aiohttp.ClientError, TimeoutError, OSError) as exc:
                self.last_error = http_error(exc)
                return None
            except ValueError as exc:  # not JSON
                self.last_error = f"refused: {method} {path}: invalid answer ({exc})"[:300]
                return None
        return None

    @staticmethod
    async def _problem(reply: aiohttp.ClientResponse) -> str:
        try:
            problem = await reply.json()
            return str(problem.get("title") or "") + (
                f" ({problem['detail']})" if problem.get("detail") else "")
        except (aiohttp.ContentTypeError, ValueError, AttributeError):
            return (await reply.text())[:200]

    async def pages(self, path: str, params: dict[str, Any] | None = None
                    ) -> list[dict[str, Any]] | None:
        """Every object of a list, page by page; None if a page could not be read."""
        found: list[dict[str, Any]] = []
        while True:
            page = await self.request("GET", path, params={**(params or {}),
                                                           "skip": len(found), "limit": PAGE})
            if page is None:
                return None
            if not isinstance(page, list):
                self.last_error = f"refused: GET {path}: a list expected"
                return None
            found.extend(p for p in page if isinstance(p, dict))
            if len(page) < PAGE:
                return found

    async def programs(self) -> list[dict[str, Any]] | None:
        return await self.pages("/programs")

    async def events(self, program_id: str) -> list[dict[str, Any]] | None:
        return await self.pages("/events", {"programID": program_id})

    # sent (the outbox's calls) -----------------------------------------------------------
    async def send_report(self, stored: dict[str, Any]) -> bool:
        """``POST /reports`` of a stored report body; True if the VTN created it."""
        return await self.request("POST", "/reports", body=stored["body"]) is not None

    async def send_answer(self, row: EventRow | None, response: Response) -> bool:
        """The manager's answer as OpenADR 3 expresses it: a report on the event
        (:func:`~leader_console.openadr.v3.reports.answer_report`); nothing for a cancelled
        event, which the VTN deleted."""
        body = answer_report(row, response, self.client_name, self.resource)
        if body is None:
            self.last_error = None
            return True
        return await self.request("POST", "/reports", body=body) is not None

    async def subscribe(self, body: dict[str, Any]) -> str | None:
        made = await self.request("POST", "/subscriptions", body=body)
        return None if not isinstance(made, dict) else str(made.get("id") or "") or None

    async def unsubscribe(self, subscription_id: str) -> None:
        await self.request("DELETE", f"/subscriptions/{subscription_id}")
