"""Local router meshes for ``deploy/launch.py --routers N`` (plain tcp on loopback).

Router i listens on its own loopback port and connects to every router before it, so the N
routers form one mesh; every client lists all N endpoints and reconnects to another router
when its own dies.  Across hosts use the mTLS mesh of ``deploy/secure/make_certs.py
--router`` instead (docs/deploy.md).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from edge_agent.net.session import free_port

ROUTER = [sys.executable, "-m", "edge_agent.cli.router"]  # campus-router


@dataclass(frozen=True)
class RouterMesh:
    endpoints: tuple[str, ...]

    @classmethod
    def on_loopback(cls, count: int, first_port: int | None = None) -> RouterMesh:
        if count < 1:
            raise ValueError(f"--routers must be at least 1, got {count}")
        ports = [first_port + i if first_port else free_port() for i in range(count)]
        return cls(tuple(f"tcp/127.0.0.1:{port}" for port in ports))

    def names(self) -> list[str]:
        return ["router"] if len(self.endpoints) == 1 else \
            [f"router-{i + 1}" for i in range(len(self.endpoints))]

    def commands(self) -> list[tuple[str, list[str]]]:
        """(name, command) of each router: listen on its endpoint, connect to the earlier."""
        return [(name, [*ROUTER, "--listen", endpoint,
                        *[arg for other in self.endpoints[:i] for arg in ("--connect", other)]])
                for i, (name, endpoint) in enumerate(zip(self.names(), self.endpoints,
                                                         strict=True))]

    def connect_arguments(self) -> list[str]:
        """A client's ``--connect`` flags: every router."""
        return [arg for endpoint in self.endpoints for arg in ("--connect", endpoint)]
