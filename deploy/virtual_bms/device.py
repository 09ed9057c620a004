"""A virtual building management system (BMS): one building over BACnet/IP and Modbus TCP.

    virtual-bms --building B3 --bacnet-address 127.0.0.1/32:47813 --device-instance 3003 \\
        --modbus-port 15023 --time-scale 60 --epoch 1760000000 --start 15:45

The building (``--physics``) runs on the campus clock of the run under its own thermostat: its
power follows the effective zone setpoint, never a power command.  ``eq1`` (the default) is
eq. (1) of the building's campus-file row, i.e. *the agent's own model*: a controller meets
exactly the plant it assumes.  ``energyplus`` is an ASHRAE 90.1 prototype run by EnergyPlus
(``--model``, ``--weather``, ``--date``; docs/energyplus.md), a building the agent does not
model; the campus file is then not read.  A heartbeat
watchdog releases the DR priority when the agent falls silent.  Prints READY once both servers
listen; SIGTERM/SIGINT stop it.  Objects, physics, watchdog: docs/integrator.md, "The virtual BMS".
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import logging
import signal
import struct
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

from bacpypes3.app import Application
from bacpypes3.basetypes import EngineeringUnits, IPMode, PriorityValue
from bacpypes3.local.analog import AnalogInputObject, AnalogValueObject, AnalogValueObjectCmd
from bacpypes3.local.binary import BinaryValueObjectCmd
from bacpypes3.local.cmd import Commandable
from bacpypes3.local.device import DeviceObject
from bacpypes3.local.networkport import NetworkPortObject
from bacpypes3.primitivedata import Real
from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from deploy.virtual_bms.physics import ThermostatBuilding
from deploy.virtual_bms.watchdog import HeartbeatWatchdog
from edge_agent.cli.args import add_version_argument
from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import DEFAULT_CAMPUS, ConfigError, load_campus
from edge_agent.core.thermal import AmbientProfile, BuildingParameters

READ_INPUT_REGISTERS = 4  # Modbus function code
SCAN_S = 0.05  # wall seconds between physics/watchdog scans
log = logging.getLogger("virtual-bms")


def to_unit(celsius: float, fahrenheit: bool) -> float:
    return celsius * 9.0 / 5.0 + 32.0 if fahrenheit else celsius


def from_unit(value: float, fahrenheit: bool) -> float:
    return (value - 32.0) * 5.0 / 9.0 if fahrenheit else value


def float32_registers(value: float, word_order: str) -> list[int]:
    """FLOAT32 as two 16-bit registers, big-endian bytes; ``word_order`` which word first."""
    high, low = struct.unpack(">HH", struct.pack(">f", value))
    return [high, low] if word_order == "big" else [low, high]


class BuildingPhysics(Protocol):
    """What a scan reads from and drives in the building behind the objects."""

    clock: CampusClock

    @property
    def own_setpoint_c(self) -> float: ...  # the building's own (scheduled) setpoint
    @property
    def temperature_c(self) -> float: ...
    @property
    def power_kw(self) -> float: ...
    @property
    def outdoor_air_c(self) -> float: ...

    def advance(self, wall: float, effective_c: float, commanded: bool) -> None:
        """To the campus time of ``wall`` under ``effective_c``; ``commanded``: a priority
        slot of the setpoint is written (else the effective value is the relinquish
        default, the building's own)."""

    def describe(self) -> str: ...

    def close(self) -> None: ...


class Eq1Physics:
    """``--physics eq1``: eq. (1) of the building's campus-file row under a PI thermostat
    (physics.py) -- the agent's own model of it."""

    def __init__(self, args: argparse.Namespace) -> None:
        campus = load_campus(args.campus)
        rows = [b for b in campus.buildings if b.id == args.building]
        if not rows:
            raise ConfigError(f"{args.campus}: no building {args.building!r} "
                              f"(buildings: {', '.join(campus.ids)})")
        self.clock = CampusClock.from_args(args.epoch, args.start, args.time_scale,
                                           campus.calendar)
        self.building = ThermostatBuilding(BuildingParameters.from_config(rows),
                                           AmbientProfile.of_campus(campus),
                                           self.clock.origin_s)

    @property
    def own_setpoint_c(self) -> float:
        return self.building.own_setpoint_c

    @property
    def temperature_c(self) -> float:
        return self.building.temperature_c

    @property
    def power_kw(self) -> float:
        return self.building.power_kw

    @property
    def outdoor_air_c(self) -> float:
        return float(self.building.ambient(self.building.time_s))

    def advance(self, wall: float, effective_c: float, commanded: bool) -> None:
        now = self.clock.campus_time(wall)
        if now > self.building.time_s:
            self.building.advance(now, effective_c)

    def describe(self) -> str:
        return (f"eq. (1) of the campus file; thermostat K_p "
                f"{self.building.thermostat.gain_kw_per_c:.1f} kW/degC, "
                f"T_i {self.building.thermostat.integral_time_s:.0f} s")

    def close(self) -> None:
        pass


def make_physics(args: argparse.Namespace) -> BuildingPhysics:
    if args.physics == "energyplus":
        # lazy import: EnergyPlus is an optional extra, and its library loads slowly
        from deploy.energyplus.bms_physics import physics_of_args

        return physics_of_args(args)
    return Eq1Physics(args)


class BacnetObjects:
    """The device's objects, and what the physics reads from and writes to them."""

    def __init__(self, args: argparse.Namespace, own_setpoint_c: float, temperature_c: float,
                 power_kw: float, outdoor_air_c: float) -> None:
        self.fahrenheit = bool(args.fahrenheit)
        units = EngineeringUnits("degreesFahrenheit" if self.fahrenheit else "degreesCelsius")
        own = to_unit(own_setpoint_c, self.fahrenheit)
        name = f"{args.building}"
        self.device = DeviceObject(objectIdentifier=("device", args.device_instance),
                                   objectName=f"virtual-bms-{name}", vendorIdentifier=999)
        self.port = NetworkPortObject(args.bacnet_address, objectIdentifier=("network-port", 1),
                                      objectName="NetworkPort-1")
        if args.bbmd:  # the device is its subnet's BBMD too, as BMS controllers often are
            self.port.bacnetIPMode = IPMode.bbmd
            self.port.bbmdAcceptFDRegistrations = True
            self.port.bbmdForeignDeviceTable = []
            self.port.bbmdBroadcastDistributionTable = []
        self.zone = AnalogInputObject(objectIdentifier=("analog-input", 1),
                                      objectName=f"{name}-zone-temperature", units=units,
                                      presentValue=to_unit(temperature_c, self.fahrenheit))
        self.setpoint = limited_setpoint(args.setpoint_limits,
                                         objectIdentifier=("analog-value", 1),
                                         objectName=f"{name}-zone-setpoint", units=units,
                                         presentValue=own, relinquishDefault=own)
        self.outdoor = AnalogInputObject(objectIdentifier=("analog-input", 3),
                                         objectName=f"{name}-outdoor-air", units=units,
                                         presentValue=to_unit(outdoor_air_c, self.fahrenheit))
        self.heartbeat = heartbeat_object(args.heartbeat, f"{name}-dr-heartbeat")
        self.power = AnalogInputObject(objectIdentifier=("analog-input", 10),
                                       objectName=f"{name}-building-power",
                                       units=EngineeringUnits("kilowatts"), presentValue=power_kw)

    def objects(self) -> list[Any]:
        return [self.device, self.port, self.zone, self.setpoint, self.outdoor, self.heartbeat,
                self.power]

    def effective_setpoint_c(self) -> float:
        return from_unit(float(self.setpoint.presentValue), self.fahrenheit)

    def slot_occupied(self, priority: int) -> bool:
        return self.setpoint.priorityArray[priority - 1].null is None

    def any_slot_occupied(self) -> bool:
        return any(slot.null is None for slot in self.setpoint.priorityArray)

    def set_own_setpoint(self, celsius: float) -> None:
        """The relinquish default follows the building's own schedule (the present value
        with it, when no slot is written)."""
        own = to_unit(celsius, self.fahrenheit)
        if float(self.setpoint.relinquishDefault) != own:
            self.setpoint.relinquishDefault = own
            self.setpoint.recalculating()

    def relinquish(self, priority: int) -> None:
        for obj in (self.setpoint, self.heartbeat):
            if getattr(obj, "priorityArray", None) is not None:  # a plain heartbeat has none
                obj.priorityArray[priority - 1] = PriorityValue(null=())

    def publish(self, physics: BuildingPhysics) -> None:
        self.zone.presentValue = to_unit(physics.temperature_c, self.fahrenheit)
        self.outdoor.presentValue = to_unit(physics.outdoor_air_c, self.fahrenheit)
        self.power.presentValue = physics.power_kw


def limited_setpoint(limits: tuple[float, float] | None, **properties: Any) -> Any:
    """The zone setpoint AV 1; with ``limits`` (in its units) a BMS that clamps the setpoint it
    runs to its own range, as many do (a setpoint high limit): 26.0 written at priority 10
    stays in slot 10, the present value (what the building runs) is 25.5 under a high limit of
    25.5."""
    if limits is None:
        return AnalogValueObjectCmd(**properties)
    low, high = limits

    class LimitedSetpoint(AnalogValueObjectCmd):  # type: ignore[misc]
        def recalculating(self) -> None:
            super().recalculating()  # the highest non-null slot, else the default
            clamped = min(max(float(self.presentValue), low), high)
            # past Commandable's own __setattr__, which would write priority 16
            super(Commandable, self).__setattr__("presentValue", Real(clamped))
    return LimitedSetpoint(**properties)


def limits_argument(text: str) -> tuple[float, float]:
    try:
        low, high = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI, got {text!r}") from None
    if not low < high:
        raise argparse.ArgumentTypeError(f"expected LO < HI, got {text!r}")
    return low, high


def heartbeat_object(kind: str, name: str) -> Any:
    """The DR heartbeat as BMSes give it: a commandable analog value (AV 2), a plain writable
    one without a priority array (AV 2), or a commandable binary value (BV 2)."""
    if kind == "binary":
        return BinaryValueObjectCmd(objectIdentifier=("binary-value", 2), objectName=name,
                                    presentValue="inactive", relinquishDefault="inactive")
    if kind == "plain":
        return AnalogValueObject(objectIdentifier=("analog-value", 2), objectName=name,
                                 units=EngineeringUnits("noUnits"), presentValue=0.0)
    return AnalogValueObjectCmd(objectIdentifier=("analog-value", 2), objectName=name,
                                units=EngineeringUnits("noUnits"), presentValue=0.0,
                                relinquishDefault=0.0)


class VirtualBms:
    """Physics, BACnet objects, Modbus registers and the watchdog of one building."""

    def __init__(self, args: argparse.Namespace, physics: BuildingPhysics) -> None:
        self.name = str(args.building)
        self.physics = physics
        self.clock = physics.clock
        self.priority = int(args.dr_priority)
        self.word_order = str(args.word_order)
        self.bacnet = BacnetObjects(args, physics.own_setpoint_c, physics.temperature_c,
                                    physics.power_kw, physics.outdoor_air_c)
        self.watchdog = HeartbeatWatchdog(args.heartbeat_timeout)
        self.registers = float32_registers(physics.power_kw, self.word_order)
        self.modbus_port = int(args.modbus_port)
        self.bacnet_address = str(args.bacnet_address)

    def scan(self, wall: float) -> None:
        """Advance the building to the campus time of ``wall``; run the watchdog; publish."""
        self.physics.advance(wall, self.bacnet.effective_setpoint_c(),
                             self.bacnet.any_slot_occupied())
        self.bacnet.set_own_setpoint(self.physics.own_setpoint_c)
        occupied = self.bacnet.slot_occupied(self.priority)
        if self.watchdog.observe(float(self.bacnet.heartbeat.presentValue), occupied, wall):
            self.bacnet.relinquish(self.priority)
            log.warning("watchdog: heartbeat unchanged for %.1f s; relinquished priority %d "
                        "of the setpoint (now %.2f), back on the building's own schedule",
                        self.watchdog.timeout_s, self.priority,
                        self.bacnet.effective_setpoint_c())
        self.bacnet.publish(self.physics)
        self.registers[:] = float32_registers(self.physics.power_kw, self.word_order)

    async def read_power(self, function_code: int, start_address: int, address: int, count: int,
                         current_registers: list[int],
                         set_values: list[int] | list[bool] | None) -> None:
        """pymodbus action: every read of the input registers sees the latest scan's power."""
        if function_code == READ_INPUT_REGISTERS:
            current_registers[0:2] = self.registers

    def modbus_device(self) -> SimDevice:
        """Unit 1, separate blocks: the meter's input registers 0–1; one placeholder each of
        coils, discrete inputs and holding registers (pymodbus needs every block)."""
        bits = [SimData(0, values=[False] * 16, datatype=DataType.BITS)]
        holding = [SimData(0, values=[0], datatype=DataType.REGISTERS)]
        inputs = [SimData(0, values=list(self.registers), datatype=DataType.REGISTERS)]
        return SimDevice(id=1, simdata=(bits, list(bits), holding, inputs),
                         action=self.read_power)


async def serve(bms: VirtualBms, stop: asyncio.Event) -> None:
    app = Application.from_object_list(bms.bacnet.objects())
    modbus = ModbusTcpServer(bms.modbus_device(), address=("127.0.0.1", bms.modbus_port))
    await modbus.serve_forever(background=True)
    try:
        log.info("%s: BACnet device %s at %s, Modbus TCP 127.0.0.1:%d; %s; watchdog %.1f s "
                 "at priority %d", bms.name, bms.bacnet.device.objectIdentifier,
                 bms.bacnet_address, bms.modbus_port, bms.physics.describe(),
                 bms.watchdog.timeout_s, bms.priority)
        print("READY", flush=True)
        while not stop.is_set():  # a plain sleep: no task and timer per scan
            bms.scan(time.time())
            await asyncio.sleep(SCAN_S)
    finally:
        await modbus.shutdown()  # type: ignore[no-untyped-call]
        app.close()
        log.info("stopped at %.2f degC, %.1f kW", bms.physics.temperature_c,
                 bms.physics.power_kw)


async def run(args: argparse.Namespace) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    physics = make_physics(args)
    try:
        prepare = getattr(physics, "prepare", None)  # EnergyPlus: start, catch up the clock
        if prepare is not None:
            waiting = asyncio.ensure_future(asyncio.to_thread(prepare))
            stopping = asyncio.ensure_future(stop.wait())
            await asyncio.wait({waiting, stopping}, return_when=asyncio.FIRST_COMPLETED)
            if stop.is_set():
                return
            stopping.cancel()
            waiting.result()
        await serve(VirtualBms(args, physics), stop)
    finally:
        physics.close()


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="virtual-bms", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_version_argument(p)
    p.add_argument("--campus", type=Path, default=DEFAULT_CAMPUS, metavar="FILE",
                   help="the campus file (--physics eq1 only: its building row and ambient)")
    p.add_argument("--building", required=True, metavar="ID")
    p.add_argument("--bacnet-address", required=True, metavar="ADDR",
                   help="bacpypes3 address of the device, e.g. 127.0.0.1/32:47813")
    p.add_argument("--device-instance", type=int, required=True, metavar="N")
    p.add_argument("--modbus-port", type=int, required=True, metavar="PORT")
    p.add_argument("--word-order", choices=["big", "little"], default="big",
                   help="which 16-bit word of the FLOAT32 power comes first")
    p.add_argument("--fahrenheit", action="store_true",
                   help="zone temperature and setpoint in degreesFahrenheit")
    p.add_argument("--dr-priority", type=int, default=10, choices=range(1, 17), metavar="1..16",
                   help="the DR agent's write priority the watchdog releases (default 10)")
    p.add_argument("--heartbeat-timeout", type=float, default=30.0, metavar="S",
                   help="wall seconds without a heartbeat change before the watchdog "
                        "releases the DR slot (default 30)")
    p.add_argument("--heartbeat", choices=["commandable", "plain", "binary"],
                   default="commandable",
                   help="the DR heartbeat: a commandable analog value AV 2 (default), a plain "
                        "AV 2 without a priority array, or a commandable binary value BV 2")
    physics = p.add_argument_group("the building (--physics)")
    physics.add_argument("--physics", choices=["eq1", "energyplus"], default="eq1",
                         help="eq1 (default): eq. (1) of the campus file's row under a PI "
                              "thermostat -- the agent's own model, so the agent meets the "
                              "plant it assumes; energyplus: an ASHRAE 90.1 prototype run by "
                              "EnergyPlus on TMY3 weather, a building the agent does not model "
                              "(docs/energyplus.md)")
    physics.add_argument("--model", default="office_medium", metavar="NAME",
                         help="energyplus: the prototype (deploy/energyplus/catalogue.py; "
                              "default office_medium)")
    physics.add_argument("--weather", default="denver", metavar="NAME",
                         help="energyplus: the TMY3 weather site (default denver)")
    physics.add_argument("--date", type=_date, default=None, metavar="YYYY-MM-DD",
                         help="energyplus: the first simulated local day (default: the "
                              "campus clock's day at the epoch)")
    physics.add_argument("--days", type=int, default=1, metavar="N",
                         help="energyplus: simulated days from --date (default 1); the BMS "
                              "stops with an error when the campus clock passes their end")
    physics.add_argument("--time-zone", metavar="IANA",
                         help="energyplus: the campus time zone (default: the weather "
                              "site's)")
    physics.add_argument("--run-dir", type=Path, metavar="DIR",
                         help="energyplus: EnergyPlus's files (default: a temporary "
                              "directory)")
    physics.add_argument("--ready-timeout", type=float, default=180.0, metavar="S",
                         help="energyplus: wall seconds for EnergyPlus to size the building "
                              "and catch up with the campus clock (default 180)")
    clock = p.add_argument_group("campus clock")
    clock.add_argument("--time-scale", type=float, default=1.0, metavar="K")
    clock.add_argument("--epoch", type=float, metavar="UNIX_S", help="default: now")
    clock.add_argument("--start", metavar="HH:MM", help="campus time at the epoch")
    p.add_argument("--setpoint-limits", type=limits_argument, metavar="LO,HI",
                   help="the BMS runs the setpoint clamped to LO..HI (its units)")
    p.add_argument("--bbmd", action="store_true",
                   help="the device is also a BBMD that accepts foreign-device registrations "
                        "(an agent on another IP subnet)")
    p.add_argument("--log-level", default="info")
    return p


def _date(text: str) -> dt.date:
    try:
        return dt.date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a date YYYY-MM-DD") from None


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(stream=sys.stderr, level=args.log_level.upper(),
                        format=f"[bms {args.building}] %(asctime)s %(levelname)s %(message)s",
                        datefmt="%H:%M:%S")
    try:
        asyncio.run(run(args))
    except (ConfigError, ValueError, OSError) as exc:
        print(f"virtual-bms: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # the building failed (EnergyPlus), after a clean stop
        print(f"virtual-bms: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
