"""OAuth2 client credentials (RFC 6749 4.4) for the OpenADR 3 VEN: a bearer token, refreshed.

The token endpoint is ``--token-url``, else the one the VTN names at ``GET /auth/server``
(3.1), else the VTN's own ``POST /auth/token`` (3.0).  A token is fetched again before it
expires (a quarter of its lifetime ahead, at most a minute) and whenever the VTN answers 401
(:meth:`TokenSource.invalidate`); client credentials carry no refresh token, a new grant is
the refresh.
"""

from __future__ import annotations

import logging
import time
from urllib.parse import urljoin

import aiohttp
from pydantic import ValidationError

from leader_console.openadr.v3.models import AuthServerInfo, TokenResponse

log = logging.getLogger("leader_console.openadr.service")
REFRESH_AHEAD_MAX_S = 60.0
REFRESH_AHEAD_FRACTION = 0.25


class TokenError(Exception):
    """No token: ``unreachable: …`` (try again later) or ``refused: …`` (credentials)."""


def http_error(exc: BaseException) -> str:
    return f"unreachable: {type(exc).__name__}: {exc}"


class TokenSource:
    def __init__(self, vtn_url: str, client_id: str, client_secret: str,
                 token_url: str | None = None, scope: str | None = None) -> None:
        self.vtn_url = vtn_url.rstrip("/")
        self.client_id, self._secret, self.scope = client_id, client_secret, scope
        self.token_url = token_url
        self._token: str | None = None
        self._refresh_at = 0.0  # monotonic
        self.grants = 0  # tokens obtained since start

    def invalidate(self) -> None:
        """The VTN refused the token (401): the next request fetches a new one."""
        self._token = None

    async def token(self, session: aiohttp.ClientSession) -> str:
        if self._token is None or time.monotonic() >= self._refresh_at:
            await self._grant(session)
        assert self._token is not None
        return self._token

    async def _endpoint(self, session: aiohttp.ClientSession) -> str:
        if self.token_url is None:
            try:
                async with session.get(f"{self.vtn_url}/auth/server") as reply:
                    if reply.status == 200:
                        info = AuthServerInfo.model_validate(await reply.json())
                        self.token_url = urljoin(self.vtn_url + "/", info.token_url)
                    else:  # a 3.0 VTN: its own token endpoint
                        self.token_url = f"{self.vtn_url}/auth/token"
            except (aiohttp.ClientError, TimeoutError, OSError) as exc:
                raise TokenError(http_error(exc)) from None
            except (ValidationError, ValueError) as exc:
                raise TokenError(f"refused: /auth/server: {exc}"[:300]) from None
            log.info("OAuth2 token endpoint %s", self.token_url)
        return self.token_url

    async def _grant(self, session: aiohttp.ClientSession) -> None:
        url = await self._endpoint(session)
        form = {"grant_type": "client_credentials", "client_id": self.client_id,
                "client_secret": self._secret, **({"scope": self.scope} if self.scope else {})}
        try:
            async with session.post(url, data=form) as reply:
                if reply.status != 200:
                    text = (await reply.text())[:200]
                    raise TokenError(f"refused: token endpoint HTTP {reply.status}: {text}")
                granted = TokenResponse.model_validate(await reply.json())
        except (aiohttp.ClientError, TimeoutError, OSError) as exc:
            raise TokenError(http_error(exc)) from None
        except (ValidationError, ValueError) as exc:
            raise TokenError(f"refused: token endpoint answer: {exc}"[:300]) from None
        if granted.token_type.lower() != "bearer":
            raise TokenError(f"refused: token type {granted.token_type!r}, Bearer expected")
        self._token = granted.access_token
        lifetime = float(granted.expires_in) if granted.expires_in else float("inf")
        ahead = min(REFRESH_AHEAD_MAX_S, REFRESH_AHEAD_FRACTION * lifetime)
        self._refresh_at = time.monotonic() + lifetime - ahead
        self.grants += 1
        (log.info if self.grants == 1 else log.debug)(
            "OAuth2 token %d for %s, valid %s s", self.grants, self.client_id,
            granted.expires_in)
