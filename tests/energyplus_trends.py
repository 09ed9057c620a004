"""A minimal offline EnergyPlus trend generator for the commissioning test (test support).

Runs one of pyenergyplus's ASHRAE 90.1 prototypes (Denver) at a 1-min zone timestep through the
EnergyPlus API and writes the BMS trend log ``leader-console commission`` reads
(docs/commissioning.md): ``time_utc, zone_temperature_c, cooling_setpoint_c,
facility_power_kw, outdoor_air_c``.  An optional bump raises every zone's cooling setpoint by
``bump_c`` for ``bump_s`` (actuator "Zone Temperature Control"/"Cooling Setpoint").

EnergyPlus runs in local standard time without daylight saving (the RunPeriod says so); Denver
standard time is UTC−7 (``Etc/GMT+7``), so ``time_utc`` is local + 7 h.  Each row is one minute:
its start, the zone temperatures and setpoint at its end, the mean power over it.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import re
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

UTC_OFFSET_H = -7  # Denver standard time
MODELS = {"office_small": "ASHRAE901_OfficeSmall_STD2019_Denver.idf",
          "office_medium": "ASHRAE901_OfficeMedium_STD2019_Denver.idf",
          "retail": "ASHRAE901_RetailStandalone_STD2019_Denver.idf"}
WEATHER = "USA_CO_Denver-Aurora-Buckley.AFB.724695_TMY3.epw"
DROPPED = ("runperiod", "timestep", "output:variable", "output:meter", "output:meter:meterfileonly",
           "output:table:monthly", "output:table:timebins", "output:sqlite", "outputcontrol:files",
           "output:variabledictionary", "output:table:summaryreports")


def data_file(*parts: str) -> Path:
    return Path(str(resources.files("pyenergyplus").joinpath("data", *parts)))


def idf_objects(text: str) -> list[list[str]]:
    """Each object's fields (comments stripped)."""
    body = "\n".join(line.split("!", 1)[0] for line in text.splitlines())
    return [[f.strip() for f in chunk.split(",")] for chunk in body.split(";") if chunk.strip()]


@dataclass(frozen=True)
class Prototype:
    idf: str
    zones: list[str]
    cooling_schedules: list[str]  # each zone's (a zone without a thermostat: none)


def prepared(model: str, start: dt.date, days: int) -> Prototype:
    objects = idf_objects(data_file("model", MODELS[model]).read_text())
    kept = [o for o in objects if o[0].lower() not in DROPPED]
    end = start + dt.timedelta(days=days - 1)
    kept.append(["Timestep", "60"])
    kept.append(["RunPeriod", "commissioning", str(start.month), str(start.day), str(start.year),
                 str(end.month), str(end.day), str(end.year), start.strftime("%A"),
                 "No", "No", "No", "Yes", "Yes"])
    dual = {o[1].lower(): o[3] for o in objects
            if o[0].lower() == "thermostatsetpoint:dualsetpoint"}
    control = {o[2].lower(): dual[o[5].lower()] for o in objects
               if o[0].lower() == "zonecontrol:thermostat" and o[5].lower() in dual}
    # the conditioned zones: those with a cooling setpoint (plenums and attics have none)
    zones = [o[1] for o in objects if o[0].lower() == "zone" and o[1].lower() in control]
    text = "\n".join(",\n  ".join(o) + ";" for o in kept)
    return Prototype(text, zones, [control[z.lower()] for z in zones])


def simulate(model: str, start: dt.date, days: int, bumps: list[dt.datetime], bump_c: float,
             bump_s: float, out: Path, workdir: Path) -> dict[str, float]:
    """Run; write the CSV; return facts EnergyPlus reports (floor area, cooling capacity)."""
    from pyenergyplus.api import EnergyPlusAPI

    proto = prepared(model, start, days)
    idf = workdir / "in.idf"
    idf.write_text(proto.idf)
    api = EnergyPlusAPI()
    state = api.state_manager.new_state()
    api.runtime.set_console_output_status(state, False)
    ex = api.exchange
    for zone in proto.zones:
        ex.request_variable(state, "Zone Air Temperature", zone)
    ex.request_variable(state, "Facility Total Purchased Electricity Energy", "WHOLE BUILDING")
    ex.request_variable(state, "Site Outdoor Air Drybulb Temperature", "Environment")
    for schedule in set(proto.cooling_schedules):
        ex.request_variable(state, "Schedule Value", schedule)
    handles: dict[str, object] = {}
    rows: list[tuple[dt.datetime, float, float, float, float]] = []
    windows = [(b, b + dt.timedelta(seconds=bump_s)) for b in bumps]

    def local_time() -> dt.datetime:
        # the timestep ending now: hour 0-23 and minutes 1-60 of the current hour
        day = dt.datetime(start.year, ex.month(state), ex.day_of_month(state))
        return day + dt.timedelta(hours=ex.hour(state), minutes=ex.minutes(state))

    def ready() -> bool:
        if not handles:
            if not ex.api_data_fully_ready(state):
                return False
            handles["area"] = [ex.get_internal_variable_handle(state, "Zone Floor Area", z)
                               for z in proto.zones]
            handles["temp"] = [ex.get_variable_handle(state, "Zone Air Temperature", z)
                               for z in proto.zones]
            handles["act"] = [ex.get_actuator_handle(state, "Zone Temperature Control",
                                                     "Cooling Setpoint", z) for z in proto.zones]
            handles["power"] = ex.get_variable_handle(
                state, "Facility Total Purchased Electricity Energy", "WHOLE BUILDING")
            handles["oa"] = ex.get_variable_handle(state, "Site Outdoor Air Drybulb Temperature",
                                                   "Environment")
            handles["sched"] = [ex.get_variable_handle(state, "Schedule Value", s)
                                for s in proto.cooling_schedules]
            bad = [k for k, v in handles.items() if (v if isinstance(v, int) else min(v)) < 0]
            if bad:
                raise RuntimeError(f"EnergyPlus has no handle for {bad}")
        return not ex.warmup_flag(state) and ex.kind_of_sim(state) == 3  # run period

    def scheduled() -> list[float]:
        return [ex.get_variable_value(state, h) for h in handles["sched"]]  # type: ignore[attr-defined]

    def in_bump(t_end: dt.datetime) -> bool:
        return any(a < t_end <= b for a, b in windows)

    def before(state_: object) -> None:
        if not ready():
            return
        # the step about to run ends one minute after the last one reported
        t_end = local_time()
        for h, value in zip(handles["act"], scheduled(), strict=True):  # type: ignore[call-overload]
            if in_bump(t_end):
                ex.set_actuator_value(state, h, value + bump_c)
            else:
                ex.reset_actuator(state, h)

    def after(state_: object) -> None:
        if not ready():
            return
        areas = [ex.get_internal_variable_value(state, h) for h in handles["area"]]  # type: ignore[attr-defined]
        temps = [ex.get_variable_value(state, h) for h in handles["temp"]]  # type: ignore[attr-defined]
        mean = sum(a * t for a, t in zip(areas, temps, strict=True)) / sum(areas)
        t_end = local_time()
        setpoint = sum(a * s for a, s in zip(areas, scheduled(), strict=True)) / sum(areas) \
            + (bump_c if in_bump(t_end) else 0.0)
        power_kw = ex.get_variable_value(state, handles["power"]) / 60.0 / 1000.0  # J/min
        rows.append((t_end, mean, setpoint, power_kw,
                     ex.get_variable_value(state, handles["oa"])))

    api.runtime.callback_begin_zone_timestep_after_init_heat_balance(state, before)
    api.runtime.callback_end_zone_timestep_after_zone_reporting(state, after)
    code = api.runtime.run_energyplus(state, ["-d", str(workdir), "-w",
                                              str(data_file("weather", WEATHER)), str(idf)])
    if code != 0:
        raise RuntimeError(f"EnergyPlus exited {code}; see {workdir}/eplusout.err")
    with out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time_utc", "zone_temperature_c", "cooling_setpoint_c",
                         "facility_power_kw", "outdoor_air_c"])
        for t_end, theta, sp, p, oa in rows:
            t_utc = t_end - dt.timedelta(minutes=1, hours=UTC_OFFSET_H)
            writer.writerow([t_utc.strftime("%Y-%m-%dT%H:%M:%SZ"), f"{theta:.4f}", f"{sp:.3f}",
                             f"{p:.4f}", f"{oa:.3f}"])
    return reported_facts(workdir)


def reported_facts(workdir: Path) -> dict[str, float]:
    """Floor area [m²] and design cooling capacity [kW] from eplusout.eio."""
    eio = (workdir / "eplusout.eio").read_text(errors="replace")
    facts: dict[str, float] = {}
    header = next(line for line in eio.splitlines() if line.startswith("! <Zone Information>"))
    names = [f.strip() for f in header.split(",")]
    area_at, mult_at = names.index("Floor Area {m2}"), names.index("Zone Multiplier")
    facts["floor_area_m2"] = sum(
        float(f[area_at]) * float(f[mult_at]) for f in
        ([x.strip() for x in line.split(",")] for line in eio.splitlines()
         if line.startswith(" Zone Information,")) if f[-1] == "Yes")
    capacity = [float(m.group(1)) for m in re.finditer(
        r"Component Sizing Information, *Coil:Cooling[^,]*, *[^,]*, *Design Size "
        r"(?:High Speed )?Gross Rated Total Cooling Capacity \[W\], *([\d.Ee+-]+)", eio)]
    facts["cooling_capacity_kw"] = sum(capacity) / 1000.0
    return facts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", choices=sorted(MODELS), default="office_medium")
    parser.add_argument("--start", type=dt.date.fromisoformat, default=dt.date(2026, 7, 13))
    parser.add_argument("--days", type=int, default=3)
    parser.add_argument("--bump", type=dt.datetime.fromisoformat, action="append", default=[],
                        help="local standard time of a +1 °C, 30 min setpoint bump (repeatable)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        print(simulate(args.model, args.start, args.days, args.bump, 1.0, 1800.0, args.out,
                       Path(work)))


if __name__ == "__main__":
    main()
