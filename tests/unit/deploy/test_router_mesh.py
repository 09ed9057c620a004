"""deploy/router_mesh.py: N loopback routers that mesh, every client listing them all."""

from __future__ import annotations

import pytest

from deploy.router_mesh import RouterMesh


def test_each_router_connects_to_the_earlier_ones() -> None:
    mesh = RouterMesh.on_loopback(3, first_port=17447)
    assert mesh.endpoints == ("tcp/127.0.0.1:17447", "tcp/127.0.0.1:17448",
                              "tcp/127.0.0.1:17449")
    commands = dict(mesh.commands())
    assert list(commands) == ["router-1", "router-2", "router-3"]
    assert "--connect" not in commands["router-1"]
    tail = commands["router-3"][commands["router-3"].index("--listen"):]
    assert tail == ["--listen", "tcp/127.0.0.1:17449", "--connect", "tcp/127.0.0.1:17447",
                    "--connect", "tcp/127.0.0.1:17448"]
    assert mesh.connect_arguments() == ["--connect", "tcp/127.0.0.1:17447",
                                        "--connect", "tcp/127.0.0.1:17448",
                                        "--connect", "tcp/127.0.0.1:17449"]


def test_one_router_keeps_its_name_and_zero_is_refused() -> None:
    assert [name for name, _ in RouterMesh.on_loopback(1).commands()] == ["router"]
    with pytest.raises(ValueError, match="at least 1"):
        RouterMesh.on_loopback(0)
