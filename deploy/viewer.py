"""The Rerun viewer shipped in the rerun-sdk wheel, as the launcher starts it: native where a
display exists, else the web viewer served on loopback."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from urllib.parse import quote

from leader_console.simulation.recording import rerun_executable


def has_display(environ: Mapping[str, str] | None = None) -> bool:
    env = os.environ if environ is None else environ
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


@dataclass(frozen=True)
class ViewerPlan:
    """How to start a viewer: its command line, the SDKs' gRPC url, and the page to open."""

    kind: str  # "native" or "web"
    command: list[str]
    grpc_url: str
    grpc_port: int
    web_url: str | None = None  # the web viewer's page (web only)
    web_port: int | None = None


def viewer_command(kind: str, grpc_port: int, web_port: int | None = None,
                   memory_limit: str = "25%") -> ViewerPlan:
    """The rerun-sdk wheel's viewer on 127.0.0.1: ``native`` (a window; it also listens for
    SDKs on ``grpc_port``) or ``web`` (``--serve-web``: gRPC proxy + web viewer page)."""
    grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    base = [rerun_executable(), "--bind", "127.0.0.1", "--port", str(grpc_port),
            "--memory-limit", memory_limit]
    if kind == "native":
        return ViewerPlan("native", [*base, "--hide-welcome-screen", "--expect-data-soon"],
                          grpc_url, grpc_port)
    if kind != "web" or web_port is None:
        raise ValueError(f"viewer kind {kind!r} (web needs a web port)")
    page = f"http://127.0.0.1:{web_port}/?url={quote(grpc_url, safe='')}"
    return ViewerPlan("web", [*base, "--serve-web", "--web-viewer-port", str(web_port)],
                      grpc_url, grpc_port, page, web_port)
