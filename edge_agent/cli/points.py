"""``edge-agent points``: find a building's BMS points and check a point list, writing nothing.

    edge-agent points discover --bacnet-address 10.0.5.20 --device-instance 3003 \\
        --local-address 10.0.5.9/24:47808 --building B3 --out B3.toml
    edge-agent points discover --bacnet-address '*' --who-is-range 3000-3999 \\
        --bbmd 10.0.5.1:47808            # list the devices behind a BBMD
    edge-agent points probe B3.toml      # read every point once: values, slots, first writes
    edge-agent points probe --modbus 10.0.5.30:502 --unit 1 --register 0   # every byte order

``discover`` sends Who-Is, reads each device's object list and, per object, its name, units,
present value, priority array and status flags, and writes a point-list draft with a guess for
each role (marked ``# GUESS``; roles without a candidate are left commented out).  Neither
command writes to a device.  docs/integrator.md, "Discovery and probe".
"""

from __future__ import annotations

import argparse
import asyncio
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from edge_agent.bms.bacnet_client import (
    BacnetClient,
    local_application,
    peer_address,
    registered,
)
from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.discover import DeviceFound, inventory, who_is
from edge_agent.bms.draft import DraftOptions, ModbusMeter, render
from edge_agent.bms.modbus_client import ModbusClient
from edge_agent.bms.points import ModbusDevice, Point, PointsError, load_points
from edge_agent.bms.probe import orders_table, plausible_power_order, probe
from edge_agent.cli.args import add_version_argument
from edge_agent.cli.exit_codes import EXIT_OK, EXIT_RUNTIME, EXIT_USAGE
from edge_agent.config.units import parse_quantity

DISCOVERY_INSTANCE = 4_194_000  # our own device instance while discovering (no clash likely)


def progress(text: str) -> None:
    print(f"points: {text}", file=sys.stderr, flush=True)


def instance_range(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"(\d{1,7})-(\d{1,7})", text)
    if match is None or int(match.group(1)) > int(match.group(2)) or \
            int(match.group(2)) > 4194303:
        raise argparse.ArgumentTypeError(f"expected LO-HI within 0-4194303, got {text!r}")
    return int(match.group(1)), int(match.group(2))


def host_port(default_port: int) -> type:
    class HostPort:
        def __init__(self, text: str) -> None:
            host, _, port = text.rpartition(":") if ":" in text else (text, "", "")
            if not host or (port and not port.isdigit()):
                raise argparse.ArgumentTypeError(f"expected HOST[:PORT], got {text!r}")
            self.host, self.port = host, int(port) if port else default_port
    return HostPort


def parse_duration(text: str) -> float:
    return parse_quantity(text, "duration")


def seconds(text: str) -> float:
    try:
        value = parse_duration(text if not re.fullmatch(r"[\d.]+", text) else f"{text} s")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not 0 < value <= 60:
        raise argparse.ArgumentTypeError(f"expected 0 < timeout <= 60 s, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="edge-agent points", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_version_argument(parser)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    d = commands.add_parser("discover", help="Who-Is, object lists, a point-list draft")
    d.add_argument("--bacnet-address", required=True, metavar="ADDR",
                   help="the device's BACnet/IP address (host[:port]), or '*' for a broadcast "
                        "(through --bbmd if given)")
    which = d.add_mutually_exclusive_group()
    which.add_argument("--device-instance", type=int, metavar="N",
                       help="only this device")
    which.add_argument("--who-is-range", type=instance_range, metavar="LO-HI",
                       help="devices whose instance is in LO-HI")
    d.add_argument("--local-address", default="host:47808", metavar="ADDR",
                   help="our own BACnet/IP binding, also the draft's local_address, e.g. "
                        "10.0.5.9/24:47808 (the /prefix is needed for a broadcast; default "
                        "host:47808: the default interface)")
    d.add_argument("--bbmd", metavar="HOST:PORT",
                   help="register as a foreign device with this BBMD (another subnet)")
    d.add_argument("--ttl", default="900 s", metavar="DURATION",
                   help="the registration's time to live (default 900 s)")
    d.add_argument("--modbus", type=host_port(502), metavar="HOST[:PORT]",
                   help="the power meter is a Modbus TCP register: which device")
    d.add_argument("--unit", type=int, default=1, metavar="N", help="Modbus unit id (1)")
    d.add_argument("--register", type=int, default=0, metavar="R",
                   help="the meter's first register (0)")
    d.add_argument("--register-kind", choices=["input", "holding"], default="input")
    d.add_argument("--data-type", choices=["float32", "int32", "uint32", "float64", "int64"],
                   default="float32")
    d.add_argument("--building", default="CHANGE-ME", metavar="ID",
                   help="the building's id in the campus file (the draft's `building`)")
    d.add_argument("--priority", type=int, default=10, choices=range(1, 17),
                   metavar="1..16", help="the agent's write priority in the draft (10)")
    d.add_argument("--max-offset", default="1 degC", metavar="DELTA",
                   help="the draft's max_offset (at most the comfort tolerance; 1 degC)")
    d.add_argument("--max-rate", default="0.5 degC/min", metavar="RATE")
    d.add_argument("--timeout", type=seconds, default=2.0, metavar="S",
                   help="per request and for the Who-Is answers (2 s)")
    d.add_argument("--out", type=Path, metavar="FILE.toml",
                   help="write the draft here (default: print it)")
    p = commands.add_parser("probe", help="read every point of a point list once; or a "
                                          "Modbus register in every word and byte order")
    p.add_argument("points", type=Path, nargs="?", metavar="POINTS.toml")
    p.add_argument("--modbus", type=host_port(502), metavar="HOST[:PORT]",
                   help="instead of a point list: read registers of this device")
    p.add_argument("--unit", type=int, default=1, metavar="N")
    p.add_argument("--register", type=int, default=0, metavar="R")
    p.add_argument("--register-kind", choices=["input", "holding"], default="input")
    p.add_argument("--count", type=int, default=4, choices=[1, 2, 4],
                   help="registers to read (4: every 64-bit type too)")
    p.add_argument("--timeout", type=seconds, default=2.0, metavar="S",
                   help="with --modbus (a point list has its own timeouts)")
    return parser


# --- discover ----------------------------------------------------------------------------
async def _modbus_meter(args: argparse.Namespace) -> ModbusMeter:
    registers = await _registers(args.modbus.host, args.modbus.port, args.unit, args.register,
                                 args.register_kind, 4 if args.data_type.endswith("64") else 2,
                                 args.timeout)
    word, value = plausible_power_order(registers, args.data_type)
    progress(f"Modbus {args.modbus.host}:{args.modbus.port} unit {args.unit} register "
             f"{args.register}: " + ("no plausible power in either word order" if word is None
                                     else f"{value:g} with word_order {word}"))
    return ModbusMeter(args.modbus.host, args.modbus.port, args.unit, args.register,
                       args.register_kind, args.data_type, word, "big", value)


async def discover(args: argparse.Namespace) -> int:
    ttl = parse_duration(args.ttl)
    if args.bacnet_address == "*" and args.bbmd is None and "/" not in args.local_address:
        progress(f"a broadcast needs the subnet of --local-address (e.g. 10.0.5.9/24:47808), "
                 f"not {args.local_address}")
        return EXIT_USAGE
    try:
        app = local_application(args.local_address, DISCOVERY_INSTANCE, args.bbmd, ttl)
    except DeviceError as exc:
        progress(str(exc))
        return EXIT_RUNTIME
    try:
        if args.bbmd is not None:
            await registered(app, args.bbmd, args.timeout)
            progress(f"registered with BBMD {args.bbmd} as a foreign device")
        low, high = (args.device_instance, args.device_instance) \
            if args.device_instance is not None else args.who_is_range or (None, None)
        target = None if args.bacnet_address == "*" else args.bacnet_address
        progress(f"Who-Is {'(broadcast)' if target is None else target}"
                 + ("" if low is None else f" for {low}-{high}"))
        found = await who_is(app, target, low, high, args.timeout)
        if not found and target is not None and args.device_instance is not None:
            # some devices do not answer a directed Who-Is; read the device object itself
            found = [DeviceFound(args.device_instance, peer_address(target))]
        for f in found:
            progress(f"I-Am device {f.instance} at {f.address}")
        if not found:
            progress("no device answered")
            return EXIT_RUNTIME
        if len(found) > 1:
            if args.out is not None:
                progress(f"{len(found)} devices answered: pick one with --device-instance N")
                return EXIT_USAGE
            return EXIT_OK
        device = await inventory(app, found[0], args.timeout, progress)
    except DeviceError as exc:
        progress(str(exc))
        return EXIT_RUNTIME
    finally:
        app.close()
    modbus = None if args.modbus is None else await _modbus_meter(args)
    draft = render(device, DraftOptions(
        building=args.building, local_address=args.local_address, priority=args.priority,
        max_offset=args.max_offset, max_rate=args.max_rate, bbmd=args.bbmd, ttl=args.ttl,
        modbus=modbus))
    if args.out is None:
        sys.stdout.write(draft.text)
    else:
        args.out.write_text(draft.text)
        progress(f"wrote {args.out}")
    progress("guessed: " + (", ".join(draft.guessed) or "nothing")
             + ("; to fill in: " + ", ".join(draft.missing) if draft.missing else
                "; check every GUESS, then `edge-agent points probe` the file"))
    return EXIT_OK


# --- probe -------------------------------------------------------------------------------
async def _registers(host: str, port: int, unit: int, register: int, kind: str, count: int,
                     timeout_s: float) -> list[int]:
    client = ModbusClient(ModbusDevice(host=host, port=port, unit_id=unit,
                                       timeout=f"{timeout_s} s"))
    point = Point(name="probe", protocol="modbus", register=register,
                  register_kind=kind)  # type: ignore[call-arg]
    try:
        await client.open()
        return await client._registers(point, register, count)
    finally:
        client.close()


async def probe_points(path: Path) -> int:
    points = load_points(path)
    bac = None if points.bacnet is None else BacnetClient(points.bacnet)
    modbus = None if points.modbus is None else ModbusClient(points.modbus)
    try:
        if bac is not None:
            await bac.open()
        if modbus is not None:
            await modbus.open()
        report = await probe(points, bac, modbus)
    except DeviceError as exc:
        progress(str(exc))
        return EXIT_RUNTIME
    finally:
        for client in (bac, modbus):
            if client is not None:
                client.close()
    print(report.table())
    for problem in report.problems:
        print(f"PROBLEM: {problem}")
    print("nothing was written" + ("" if report.problems else
                                   "; the agent's start checks would pass"))
    return EXIT_RUNTIME if report.problems else EXIT_OK


async def probe_modbus(args: argparse.Namespace) -> int:
    try:
        registers = await _registers(args.modbus.host, args.modbus.port, args.unit,
                                     args.register, args.register_kind, args.count,
                                     args.timeout)
    except DeviceError as exc:
        progress(str(exc))
        return EXIT_RUNTIME
    print(f"{args.register_kind} registers {args.register}…{args.register + args.count - 1} "
          f"of unit {args.unit} at {args.modbus.host}:{args.modbus.port}")
    print(orders_table(registers))
    print("point list: ABCD word_order big, byte_order big; CDAB word_order little; "
          "BADC byte_order little; DCBA both little")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "discover":
            return asyncio.run(discover(args))
        if args.modbus is not None:
            if args.points is not None:
                parser.error("probe: a point list or --modbus, not both")
            return asyncio.run(probe_modbus(args))
        if args.points is None:
            parser.error("probe: give a point list, or --modbus HOST[:PORT]")
        return asyncio.run(probe_points(args.points))
    except (PointsError, ValueError) as exc:
        print(f"edge-agent points: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
