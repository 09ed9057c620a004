"""One building's edge agent, and the parts every process of a campus shares.

Sub-packages, lowest first (each imports only those before it; ``tests/unit/test_layering.py``):

    config/     the campus file, physical units at the boundary, the state directory
    core/       the control mathematics, eq. (1)–(15) and beyond; numpy and pydantic only
    clock/      the campus clock and clock sanity across hosts
    net/        Zenoh: sessions, the key space, the versioned wire messages, the plan channel
    plant/      the Plant protocol; eq. (1) simulated for one building; CSV replay
    dashboard/  Rerun: the dashboard's schema and a stream that never blocks its producer
    bms/        a real building's BMS: point list, BACnet/IP and Modbus TCP, safe actuation
    meter/      the campus main meter process and its 1-min history (SQLite)

The agent itself is the modules at this level (``agent``: the loop; ``tick``: one control
tick; ``link``: its Zenoh side; ``leader``: B0's reference; ``reading_guard``, ``inbox``,
``tick_record``, the checkpoints, ``dashboard_feed``).  ``cli/`` holds the programs
(``edge-agent``, ``campus-meter``, ``campus-router``) and what they share.  See
``docs/architecture.md``.
"""

import os as _os

# the package's version, read by setuptools from here (pyproject.toml: dynamic); a literal, as
# importlib.metadata costs every process ~0.1 s at start
__version__ = "0.2.0"

# Agents write footer-less .rrd files on purpose (a footer's manifest would grow for the whole
# life of the agent; `leader-console merge` writes one).  Rerun's file sink warns about that at
# every start; it reads RUST_LOG once, when rerun is first imported, so this must run before.
_os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=error")
