"""BmsPlant against real protocol servers on loopback: a bacpypes3 BACnet/IP device and a
pymodbus Modbus TCP meter (tests/bms_devices.py), no mocks of either."""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from bms_devices import BacnetObjects, Devices, ModbusMeter, bms_devices
from campus_time import at
from numpy.testing import assert_allclose

from edge_agent.bms.own_writes import OwnWrites
from edge_agent.bms.plant import BmsPlant
from edge_agent.bms.points import PointsError, load_points
from edge_agent.bms.setpoint_base import SetpointBase
from edge_agent.config.campus import BaseLoadProfile, CampusConfig
from edge_agent.core.thermal import AmbientProfile
from edge_agent.reading_guard import ReadingGuard

pytestmark = pytest.mark.integration

T0 = at("16:00")
SETPOINT, HEARTBEAT = "analog-value,1", "analog-value,2"


@pytest.fixture
def devices(tmp_path: Path) -> Iterator[Devices]:
    with bms_devices(tmp_path) as found:
        yield found


def make_plant(devices: Devices, campus: CampusConfig, writes_file: Path | None = None,
               **sections: Any) -> BmsPlant:
    if sections:
        devices.write_points(**sections)
    return BmsPlant(load_points(devices.points_file), campus.building("B3"),
                    AmbientProfile.of_campus(campus), start_wait_s=2.0,
                    writes_file=writes_file)


def test_reads_weighted_zones_and_converts_units(tmp_path: Path,
                                                campus_config: CampusConfig) -> None:
    # a °F device (75.2 °F = 24 °C, 78.8 °F = 26 °C) and a BACnet meter in W
    objects = BacnetObjects(zone_units="degF", zone_values=(75.2, 78.8), meter_units="W",
                            meter_value=212_500.0)
    with bms_devices(tmp_path, objects) as devices:
        zones = [{"name": "zone-1", "protocol": "bacnet", "object": "analog-input,1",
                  "units": "degF", "weight": 3.0},
                 {"name": "zone-2", "protocol": "bacnet", "object": "analog-input,2",
                  "units": "degF", "weight": 1.0}]
        meter = {"name": "bacnet-meter", "protocol": "bacnet", "object": "analog-input,10",
                 "units": "W"}
        plant = make_plant(devices, campus_config, zone_temperatures=zones, power_meter=meter)
        try:
            reading = plant.read(T0)
            assert reading.fault is None
            # weights 3:1 normalised: (3·24 + 26)/4
            assert_allclose(reading.temperature_c, 24.5, atol=1e-5)
            assert_allclose(reading.power_kw, 212.5, rtol=1e-6)
            assert_allclose(reading.ambient_c,
                            float(AmbientProfile.of_campus(campus_config)(T0)))
            assert plant.true_temperature() is None
        finally:
            plant.close()


def test_the_campus_files_base_load_is_taken_off_the_meter(devices: Devices,
                                                            campus_config: CampusConfig) -> None:
    """Eq. (1)'s P is the meter less the base load of B3's row (docs/commissioning.md)."""
    plant = make_plant(devices, campus_config)
    try:
        raw = plant.read(T0)
    finally:
        plant.close()
    hour = campus_config.calendar.local(T0).hour
    weekday = [f"{10.0 + h} kW" for h in range(24)]
    b3 = campus_config.building("B3").model_copy(update={"base_load": BaseLoadProfile(
        weekday=weekday, weekend=["1 kW"] * 24, outdoor_air="-2 kW/degC")})
    campus = campus_config.model_copy(update={"buildings": [
        b3 if b.id == "B3" else b for b in campus_config.buildings]})
    plant = make_plant(devices, campus)
    try:
        reading = plant.read(T0)
    finally:
        plant.close()
    assert calendar_is_weekday(campus, T0)
    base = 10.0 + hour - 2.0 * (reading.ambient_c - b3.setpoint)
    assert reading.fault is None and raw.fault is None
    assert_allclose(reading.power_kw, raw.power_kw - base, rtol=1e-9)


def calendar_is_weekday(campus: CampusConfig, t: float) -> bool:
    return campus.calendar.local(t).weekday() < 5


@pytest.mark.parametrize(("word_order", "byte_order"),
                         [("big", "big"), ("little", "big"), ("big", "little"),
                          ("little", "little")])
def test_float32_word_and_byte_orders(devices: Devices, campus_config: CampusConfig,
                                      word_order: str, byte_order: str) -> None:
    devices.meter.set_value(6, 187.25, "float32", word_order,  # type: ignore[arg-type]
                            byte_order)  # type: ignore[arg-type]
    meter = {"name": "main-meter", "protocol": "modbus", "register": 6,
             "register_kind": "holding", "data_type": "float32", "word_order": word_order,
             "byte_order": byte_order, "units": "kW"}
    plant = make_plant(devices, campus_config, power_meter=meter)
    try:
        assert plant.read(T0).power_kw == 187.25  # exact in float32
    finally:
        plant.close()
    # the wrong word order reads another number: the setting matters
    if word_order == "big" and byte_order == "big":
        other = make_plant(devices, campus_config, power_meter={**meter, "word_order": "little"})
        try:
            assert other.read(T0).power_kw != 187.25
        finally:
            other.close()


@pytest.mark.parametrize(("data_type", "raw", "scale", "units", "kw"),
                         [("int16", 2345, 0.1, "kW", 234.5),
                          ("uint16", 60000, 0.01, "kW", 600.0),
                          ("int32", 150_000, 1.0, "W", 150.0),
                          ("uint32", 682_421, 1.0, "BTU/h", 682_421 * 0.29307107e-3),
                          ("float32", 50.0, 1.0, "ton", 50.0 * 3.5168525)])
def test_integer_registers_with_scale_and_units(devices: Devices, campus_config: CampusConfig,
                                                data_type: str, raw: float, scale: float,
                                                units: str, kw: float) -> None:
    devices.meter.set_value(10, raw, data_type)
    meter = {"name": "main-meter", "protocol": "modbus", "register": 10,
             "data_type": data_type, "scale": scale, "units": units}
    plant = make_plant(devices, campus_config, power_meter=meter)
    try:
        assert_allclose(plant.read(T0).power_kw, kw, rtol=1e-7)
    finally:
        plant.close()


def test_writes_only_at_its_priority_and_relinquishes_on_close(
        devices: Devices, campus_config: CampusConfig) -> None:
    plant = make_plant(devices, campus_config)
    try:
        reading = plant.read(T0)
        assert reading.fault is None and reading.power_kw == 200.0
        beat = devices.bacnet.priority_array(HEARTBEAT)
        assert beat[9] == 1.0 and sum(v is not None for v in beat) == 1
        # the meter reads 230 kW, the reference 200 kW: too much power → warmer setpoint
        plant.command_ramp(0.0, T0, 5.0)  # engage at P_ref = 200 kW (meter)
        devices.meter.set_value(0, 230.0)
        plant.read(T0 + 5.0)
        plant.command_ramp(0.0, T0 + 5.0, 5.0)
        slots = devices.bacnet.priority_array(SETPOINT)
        assert [p + 1 for p, v in enumerate(slots) if v is not None] == [10]
        assert slots[9] is not None and slots[9] > 25.0  # base (relinquish default) + offset
        # rate limit 0.5 °C/min over two 5 s periods: at most 1/12 °C above the base
        assert slots[9] - 25.0 <= 2 * 5.0 * 0.5 / 60.0 + 1e-6
        assert devices.bacnet.present_value(SETPOINT) == slots[9]
        plant.read(T0 + 10.0)
        assert devices.bacnet.priority_array(HEARTBEAT)[9] == 3.0  # +1 every tick
    finally:
        plant.close()
    assert devices.bacnet.priority_array(SETPOINT) == [None] * 16
    assert devices.bacnet.present_value(SETPOINT) == 25.0  # the relinquish default
    assert devices.bacnet.priority_array(HEARTBEAT) == [None] * 16
    plant.close()  # idempotent


def test_relinquishes_its_own_stale_writes_at_start_and_records_every_write(
        tmp_path: Path, devices: Devices, campus_config: CampusConfig,
        caplog: pytest.LogCaptureFixture) -> None:
    """A crash left our writes at priority 10 on the setpoint and the heartbeat, and their
    record: both are relinquished; someone else's lower priority is left alone."""
    writes = tmp_path / "B3.bms-writes"
    plant = make_plant(devices, campus_config, writes)
    plant.read(T0)
    plant.command_ramp(-0.2, T0, 5.0)
    ours = devices.bacnet.priority_array(SETPOINT)[9]
    assert ours is not None
    recorded = OwnWrites(writes, plant.own.device)
    assert set(recorded.values) == {SETPOINT, HEARTBEAT} and recorded.values[HEARTBEAT] == 1.0
    assert recorded.is_ours(SETPOINT, ours)  # what we wrote, as the device's Real holds it
    plant.io.close()  # the crash: nothing relinquished, the record stays
    devices.bacnet.command(SETPOINT, 27.0, 14)  # someone else's, lower priority: left alone
    with caplog.at_level(logging.WARNING):
        plant = make_plant(devices, campus_config, writes)
    try:
        slots = devices.bacnet.priority_array(SETPOINT)
        assert slots[9] is None and slots[13] == 27.0
        assert devices.bacnet.priority_array(HEARTBEAT)[9] is None
        left = [r.message for r in caplog.records if "left from a previous run" in r.message]
        assert len(left) == 2 and f"{ours:g}" in left[1], left
        assert OwnWrites(writes, plant.own.device).values == {}
    finally:
        plant.close()


def test_another_writer_at_our_priority_refuses_the_start(
        tmp_path: Path, devices: Devices, campus_config: CampusConfig) -> None:
    """Priority 10 of the setpoint holds 21.5 that this agent never wrote: one line naming
    the point, the value and the priority, and nothing written anywhere."""
    devices.bacnet.command(SETPOINT, 21.5, 10)
    before = {o: devices.bacnet.priority_array(o) for o in (SETPOINT, HEARTBEAT)}
    with pytest.raises(PointsError) as refused:
        make_plant(devices, campus_config, tmp_path / "B3.bms-writes")
    message = str(refused.value)
    assert "\n" not in message
    assert message.startswith("point 'zone-setpoint' (analog-value,1): priority 10 holds "
                              "21.5, which this agent did not write"), message
    assert {o: devices.bacnet.priority_array(o) for o in (SETPOINT, HEARTBEAT)} == before
    assert not (tmp_path / "B3.bms-writes").exists()


def test_override_at_priority_8_releases_and_rejoins(devices: Devices,
                                                     campus_config: CampusConfig) -> None:
    plant = make_plant(devices, campus_config)
    guard = ReadingGuard(campus_config.building("B3").max_power_kw)
    try:
        assert guard.check(plant.read(T0)).following
        plant.command_ramp(-0.2, T0, 5.0)
        assert devices.bacnet.priority_array(SETPOINT)[9] is not None
        devices.bacnet.command(SETPOINT, 26.0, 12)  # a LOWER priority: no override
        assert plant.read(T0 + 5.0).fault is None
        devices.bacnet.command(SETPOINT, 26.0, 8)  # the operator's override
        reading = plant.read(T0 + 10.0)
        assert reading.fault == "override" and math.isfinite(reading.power_kw)
        verdict = guard.check(reading)
        assert not verdict.following and verdict.fault == "override"  # at once, no hold
        plant.release(0.0, T0 + 10.0, 5.0)  # what the agent does while not following
        slots = devices.bacnet.priority_array(SETPOINT)
        assert slots[9] is None and slots[7] == 26.0  # we stopped writing, theirs stays
        devices.bacnet.command(SETPOINT, None, 8)  # released by the operator
        for k in range(guard.settings.rejoin_periods):
            verdict = guard.check(plant.read(T0 + 15.0 + 5 * k))
            assert verdict.following == (k == guard.settings.rejoin_periods - 1)
        devices.meter.set_value(0, 180.0)
        plant.read(T0 + 30.0)
        plant.command_ramp(0.0, T0 + 30.0, 5.0)  # rejoin: P_ref re-seeded from the meter
        assert plant.local.reference.value_kw == 180.0
        # bumpless: the value in effect without our slot, the 26.0 at priority 12
        assert devices.bacnet.priority_array(SETPOINT)[9] == pytest.approx(26.0)
    finally:
        plant.close()


@pytest.mark.exclusive  # asserts on wall-clock timing
def test_unreachable_meter_and_dead_device_are_faults_within_the_timeout(
        devices: Devices, campus_config: CampusConfig) -> None:
    plant = make_plant(devices, campus_config)
    try:
        assert plant.read(T0).fault is None
        devices.meter.close()
        started = time.perf_counter()
        reading = plant.read(T0 + 5.0)
        assert reading.fault in ("unreachable", "timeout"), reading
        assert math.isnan(reading.power_kw)
        assert time.perf_counter() - started < plant.timeout_s + 0.3
        devices.bacnet.close()  # the whole BMS is gone
        started = time.perf_counter()
        reading = plant.read(T0 + 10.0)
        elapsed = time.perf_counter() - started
        assert reading.fault in ("unreachable", "timeout"), reading
        assert math.isnan(reading.temperature_c)
        assert elapsed < plant.timeout_s + 0.3, elapsed  # one bound per tick, not per point
        started = time.perf_counter()
        plant.command_ramp(0.1, T0 + 10.0, 5.0)
        plant.release(0.0, T0 + 10.0, 5.0)
        assert time.perf_counter() - started < 2 * (plant.timeout_s + 0.3)
    finally:
        started = time.perf_counter()
        plant.close()
        assert time.perf_counter() - started < 2 * (plant.timeout_s + 0.3)  # one round


def test_bad_values_are_reported(devices: Devices, campus_config: CampusConfig) -> None:
    plant = make_plant(devices, campus_config)
    guard = ReadingGuard(campus_config.building("B3").max_power_kw)
    try:
        assert guard.check(plant.read(T0)).fault is None
        devices.bacnet.set("analog-input,1", math.nan)
        reading = plant.read(T0 + 5.0)
        assert reading.fault == "bad-value" and math.isnan(reading.temperature_c)
        verdict = guard.check(reading)
        assert verdict.held and verdict.measurement.temperature_c == 24.5
        devices.bacnet.set("analog-input,1", 24.0)
        devices.meter.set_value(0, 5000.0)  # > 1.2·n·rated = 420 kW
        reading = plant.read(T0 + 10.0)
        assert reading.fault is None and reading.power_kw == 5000.0
        verdict = guard.check(reading)
        assert verdict.held and verdict.fault == "range"
        assert verdict.measurement.power_kw == 200.0
        assert guard.counts == {"bad-value": 1, "range": 1}
    finally:
        plant.close()


def test_unit_mismatch_is_refused_naming_the_point(tmp_path: Path,
                                                   campus_config: CampusConfig) -> None:
    with bms_devices(tmp_path, BacnetObjects(zone_units="degF")) as devices, \
            pytest.raises(PointsError, match=r"point 'zone-1' \(analog-input,1\).*degC.*"
                                             r"degrees-fahrenheit"):
        make_plant(devices, campus_config)  # the point list says degC
    with bms_devices(tmp_path, BacnetObjects(setpoint_units="degF")) as devices, \
            pytest.raises(PointsError, match="zone-setpoint"):
        make_plant(devices, campus_config)


def test_demand_limit_actuator_writes_a_percentage(devices: Devices,
                                                   campus_config: CampusConfig) -> None:
    actuator = {"name": "chiller-limit", "kind": "demand-limit", "object": "analog-value,3",
                "priority": 10, "units": "percent", "min_limit": 20.0, "max_limit": 100.0,
                "max_rate": "10 %/min"}
    plant = make_plant(devices, campus_config, actuator=actuator)
    rated = campus_config.building("B3").max_power_kw  # 350 kW
    try:
        plant.read(T0)  # 200 kW
        plant.command_ramp(-1.0, T0, 5.0)  # P_ref 200 → 195 kW
        slots = devices.bacnet.priority_array("analog-value,3")
        # feedforward 100·195/350 plus a trim on (195 − 200) kW, from 100·200/350
        assert slots[9] is not None and slots[9] < 100.0 * 200.0 / rated
        assert abs(slots[9] - 100.0 * 195.0 / rated) < 2.0
        assert devices.bacnet.priority_array(SETPOINT) == [None] * 16  # not the setpoint
    finally:
        plant.close()
    assert devices.bacnet.priority_array("analog-value,3") == [None] * 16
    assert devices.bacnet.present_value("analog-value,3") == 100.0


def test_readings_recover_when_the_meter_comes_back(devices: Devices,
                                                    campus_config: CampusConfig) -> None:
    plant = make_plant(devices, campus_config)
    port = devices.meter.port
    try:
        assert plant.read(T0).fault is None
        devices.meter.close()
        faults = [plant.read(T0 + 5.0 * k).fault for k in range(1, 6)]
        assert all(f in ("unreachable", "timeout") for f in faults), faults
        devices.meter = ModbusMeter(port=port)
        devices.meter.set_value(0, 190.0)
        reading = plant.read(T0 + 30.0)
        assert reading.fault is None and reading.power_kw == 190.0
    finally:
        plant.close()


def test_a_point_the_device_does_not_have_is_refused_at_start(
        devices: Devices, campus_config: CampusConfig) -> None:
    zones = [{"name": "zone-7", "protocol": "bacnet", "object": "analog-input,7",
              "units": "degC"}]
    with pytest.raises(PointsError, match=r"point 'zone-7' \(analog-input,7\): the device "
                                          r"refuses it: .*unknown-object"):
        make_plant(devices, campus_config, zone_temperatures=zones)
    meter = {"name": "main-meter", "protocol": "modbus", "register": 200, "units": "kW"}
    with pytest.raises(PointsError, match=r"point 'main-meter' \(input register 200\)"):
        make_plant(devices, campus_config, power_meter=meter)
    beat = {"name": "dr-heartbeat", "object": "analog-value,9"}  # not on the device
    with pytest.raises(PointsError, match=r"point 'dr-heartbeat' \(analog-value,9\): the "
                                          r"device refuses it: .*unknown-object"):
        make_plant(devices, campus_config, heartbeat=beat)
    beat = {"name": "dr-heartbeat", "object": "analog-input,1"}  # not writable
    with pytest.raises(PointsError, match=r"heartbeat\.object: .*a heartbeat is an analog or "
                                          r"binary value or output"):
        make_plant(devices, campus_config, heartbeat=beat)


@pytest.mark.exclusive  # asserts on wall-clock timing
def test_metered_power_follows_the_reference_over_the_wire(
        devices: Devices, campus_config: CampusConfig) -> None:
    """The test plays a building whose power follows its effective setpoint like a first-order
    lag (what a BMS's thermostat loop does), through the real BACnet setpoint and Modbus meter:
    the meter follows the ramp the controller commands, and settles on it."""
    b3 = campus_config.building("B3")
    sensitivity = b3.tcl_count / (b3.cop * b3.thermal_resistance)  # 28 kW/°C
    devices.write_points(actuator={
        "name": "zone-setpoint", "kind": "setpoint-offset", "object": SETPOINT,
        "priority": 10, "units": "degC", "max_offset": "2 degC", "max_rate": "2 degC/min"})
    plant = make_plant(devices, campus_config)
    h, tau, power = 5.0, 300.0, 200.0
    references, meters = [], []
    try:
        for k in range(720):  # one hour of campus time
            t = T0 + k * h
            devices.meter.set_value(0, power)
            reading = plant.read(t)
            assert reading.fault is None
            # 50 kW down over 500 s, then held: an offset of 50/28 = 1.79 °C, inside ±2 °C
            # (60 kW would leave 60 − 2·28 = 4 kW the clamp cannot reach)
            ramp = -0.1 if k < 100 else 0.0
            plant.command_ramp(ramp, t, h)
            references.append(plant.local.reference.value_kw)
            meters.append(power)
            setpoint = devices.bacnet.present_value(SETPOINT)
            target = 200.0 - sensitivity * (setpoint - 25.0)
            power = target + (power - target) * math.exp(-h / tau)
    finally:
        plant.close()
    error = [m - r for m, r in zip(meters, references, strict=True)]
    assert references[-1] == pytest.approx(150.0)
    assert abs(error[-1]) < 0.05  # settled on the reference (measured: 0.005 kW)
    assert max(abs(e) for e in error) < 20.0  # the lag while ramping (measured: 14.6 kW)


def test_status_flags_out_of_service_and_fault_are_reported(
        devices: Devices, campus_config: CampusConfig) -> None:
    plant = make_plant(devices, campus_config)
    try:
        assert plant.flagged == ["analog-input,1", "analog-input,2"]  # the meter is Modbus
        assert plant.read(T0).fault is None
        # an operator took the sensor out of service: its value is not the room's any more
        devices.bacnet.set_property("analog-input,2", "outOfService", True)
        assert plant.read(T0 + 5.0).fault == "stale"
        devices.bacnet.set_property("analog-input,2", "outOfService", False)
        assert plant.read(T0 + 10.0).fault is None
        devices.bacnet.set_property("analog-input,1", "reliability", "no-sensor")
        assert plant.read(T0 + 15.0).fault == "sensor-fault"
    finally:
        plant.close()


def written_setpoints(plant: BmsPlant, devices: Devices, ticks: range, t0: float,
                      ramp: float = -0.2) -> list[float]:
    """Our slot after each tick of ``ticks`` (read, then the controller's ramp)."""
    values: list[float] = []
    for k in ticks:
        plant.read(t0 + 5.0 * k)
        plant.command_ramp(ramp, t0 + 5.0 * k, 5.0)
        slot = devices.bacnet.priority_array(SETPOINT)[9]
        assert slot is not None, k
        values.append(slot)
    return values


def test_offsets_are_from_the_schedule_under_our_slot_and_follow_it(
        tmp_path: Path, campus_config: CampusConfig, caplog: pytest.LogCaptureFixture) -> None:
    """A schedule writes 23.0 °C at priority 14 over a 26.0 °C relinquish default: the first
    write is 23.0 °C (slewed from it), no write moves faster than max_rate, and a schedule
    change to 24.0 °C mid-event moves the base within two re-reads."""
    max_step = 0.5 / 60.0 * 5.0 + 1e-5  # 0.5 °C/min over a 5 s period, float32 included
    with bms_devices(tmp_path, BacnetObjects(setpoint_default=26.0)) as devices:
        devices.bacnet.command(SETPOINT, 23.0, 14)
        plant = make_plant(devices, campus_config)
        try:
            with caplog.at_level(logging.INFO):
                before = written_setpoints(plant, devices, range(0, 24), T0)
                devices.bacnet.command(SETPOINT, 24.0, 14)  # the schedule's next step
                after = written_setpoints(plant, devices, range(24, 120), T0)
        finally:
            plant.close()
        values = before + after
        assert abs(values[0] - 23.0) <= max_step, values[0]  # not 26.0, not a step
        steps = [abs(b - a) for a, b in zip([23.0, *values], values, strict=False)]
        assert max(steps) <= max_step, max(steps)
        assert plant.setpoint is not None and plant.setpoint.base is not None
        assert plant.setpoint.base == SetpointBase(24.0, "priority 14")
        # re-read every 60 s (12 ticks): the change is seen within two re-reads
        noticed = [r for r in caplog.records if "setpoint under our priority is now 24" in
                   r.message]
        assert noticed, caplog.text
        # the loop's offset (warmer: a shed, saturated at max_offset) is from 24 °C by the end
        assert values[-1] == pytest.approx(26.0, abs=1e-3)
        # on close our slot is empty again and the schedule's value is in effect
        assert devices.bacnet.priority_array(SETPOINT)[9] is None
        assert devices.bacnet.present_value(SETPOINT) == 24.0


def test_a_relinquish_default_of_zero_is_never_written(
        tmp_path: Path, campus_config: CampusConfig, caplog: pytest.LogCaptureFixture) -> None:
    with bms_devices(tmp_path, BacnetObjects(setpoint_default=0.0)) as devices:
        plant = make_plant(devices, campus_config)
        try:
            with caplog.at_level(logging.ERROR):
                for k in range(6):
                    plant.read(T0 + 5.0 * k)
                    plant.command_ramp(-0.2, T0 + 5.0 * k, 5.0)
                    assert devices.bacnet.priority_array(SETPOINT) == [None] * 16, k
            assert plant.read(T0 + 30.0).fault == "bad-value"
            refusals = [r.message for r in caplog.records if "nothing written" in r.message]
            assert len(refusals) == 1, refusals  # said once, not every tick
            assert "zone-setpoint (analog-value,1)" in refusals[0]
            assert "relinquish default" in refusals[0] and "outside 10–35 °C" in refusals[0]
        finally:
            plant.close()


def test_a_bms_that_rounds_our_write_is_not_an_override(
        devices: Devices, campus_config: CampusConfig) -> None:
    """The BMS stores what we write in 0.5 °F steps (the test plays it: it rounds our slot
    after each write).  Without a resolution that is an override at the first tick that reads
    the present value; with "0.5 degF" none over 30 minutes of following, and an operator's
    write at priority 8 is still seen at the next tick."""
    def rounded_by_the_bms() -> None:
        ours = devices.bacnet.priority_array(SETPOINT)[9]
        assert ours is not None
        fahrenheit = round((ours * 9.0 / 5.0 + 32.0) * 2.0) / 2.0
        devices.bacnet.command(SETPOINT, (fahrenheit - 32.0) * 5.0 / 9.0, 10)

    def follow(plant: BmsPlant, ticks: range) -> list[str | None]:
        faults = []
        for k in ticks:
            t = T0 + 5.0 * k
            faults.append(plant.read(t).fault)
            plant.command_ramp(-0.05, t, 5.0)
            rounded_by_the_bms()
        return faults

    actuator = {"name": "zone-setpoint", "kind": "setpoint-offset", "object": SETPOINT,
                "priority": 10, "units": "degC", "max_offset": "2 degC",
                "max_rate": "0.5 degC/min"}
    plant = make_plant(devices, campus_config, actuator=actuator)
    try:
        assert "override" in follow(plant, range(0, 12))
    finally:
        plant.close()
    plant = make_plant(devices, campus_config, actuator={**actuator, "resolution": "0.5 degF"})
    try:
        faults = follow(plant, range(0, 360))  # 30 minutes of 5 s ticks
        assert faults == [None] * 360, [f for f in faults if f]
        devices.bacnet.command(SETPOINT, 21.0, 8)  # the operator
        assert plant.read(T0 + 1800.0).fault == "override"
    finally:
        plant.close()


def test_the_local_loop_holds_while_the_guard_holds_a_reading(
        devices: Devices, campus_config: CampusConfig) -> None:
    """A power reading of 10× the truth for two ticks: the guard holds the last good one, and
    the PI's output (our setpoint) does not move on it."""
    plant = make_plant(devices, campus_config)
    guard = ReadingGuard(campus_config.building("B3").max_power_kw)
    slots: list[float | None] = []
    try:
        for k in range(12):
            t = T0 + 5.0 * k
            devices.meter.set_value(0, 2000.0 if k in (6, 7) else 200.0)
            verdict = guard.check(plant.read(t))
            assert verdict.following, k
            # what the agent's tick does (edge_agent/tick.py)
            plant.command_ramp(-0.2, t, 5.0, accepted_kw=verdict.measurement.power_kw,
                               held=verdict.fault is not None)
            slots.append(devices.bacnet.priority_array(SETPOINT)[9])
            if k in (6, 7):
                assert verdict.fault == "range" and verdict.measurement.power_kw == 200.0
    finally:
        plant.close()
    assert slots[6] == slots[7] == slots[5], slots  # held: the output did not move
    assert slots[8] != slots[7]  # and follows again


def test_several_meters_with_a_scale_factor_and_int64_sum_to_the_truth(
        devices: Devices, campus_config: CampusConfig) -> None:
    """A service meter in int16 with a SunSpec scale-factor register (14 012 × 10⁻² kW), a
    second one in int64 W (62 388 W) and a PV export subtracted (2.5 kW in float64): the
    building draws 140.12 + 62.388 − 2.5 = 200.008 kW."""
    devices.meter.set_value(20, 14_012, "int16")
    devices.meter.set_value(22, -2, "int16")  # the exponent
    devices.meter.set_value(30, 62_388, "int64", "little")
    devices.meter.set_value(40, 2.5, "float64")
    meters = [
        {"name": "service-a", "protocol": "modbus", "register": 20, "data_type": "int16",
         "scale_factor_register": 22, "units": "kW"},
        {"name": "service-b", "protocol": "modbus", "register": 30, "data_type": "int64",
         "word_order": "little", "units": "W"},
        {"name": "pv-export", "protocol": "modbus", "register": 40, "data_type": "float64",
         "units": "kW", "sign": -1}]
    plant = make_plant(devices, campus_config, power_meter=meters)
    try:
        reading = plant.read(T0)
        assert reading.fault is None
        assert_allclose(reading.power_kw, 200.008, atol=0.01)
        devices.meter.set_value(22, 99, "int16")  # a corrupt exponent is a bad value
        assert plant.read(T0 + 5.0).fault == "bad-value"
    finally:
        plant.close()


def test_a_plain_heartbeat_is_written_without_a_priority(
        tmp_path: Path, campus_config: CampusConfig) -> None:
    """A plain analog value (no priority array): the point list says so, the counter is
    written without a priority, and nothing is relinquished there on exit."""
    beat = {"name": "dr-heartbeat", "object": HEARTBEAT, "priority_array": False}
    with bms_devices(tmp_path, BacnetObjects(heartbeat="plain")) as devices:
        with pytest.raises(PointsError, match=r"point 'dr-heartbeat' \(analog-value,2\): the "
                                              r"device says it has no priority array: set "
                                              r"priority_array = false in \[heartbeat\]"):
            make_plant(devices, campus_config)
        plant = make_plant(devices, campus_config, heartbeat=beat)
        try:
            for k in range(3):
                assert plant.read(T0 + 5.0 * k).fault is None
                assert devices.bacnet.present_value(HEARTBEAT) == k + 1.0
            plant.command_ramp(-0.2, T0 + 10.0, 5.0)
        finally:
            plant.close()
        assert devices.bacnet.present_value(HEARTBEAT) == 3.0  # left as it was: a plain value
        assert devices.bacnet.priority_array(SETPOINT) == [None] * 16
    with bms_devices(tmp_path) as devices, \
            pytest.raises(PointsError, match="remove priority_array = false"):
        make_plant(devices, campus_config, heartbeat=beat)


def test_a_binary_heartbeat_toggles(tmp_path: Path, campus_config: CampusConfig) -> None:
    beat = {"name": "dr-heartbeat", "object": "binary-value,2"}
    with bms_devices(tmp_path, BacnetObjects(heartbeat="binary")) as devices:
        plant = make_plant(devices, campus_config, heartbeat=beat)
        seen = []
        try:
            for k in range(4):
                assert plant.read(T0 + 5.0 * k).fault is None
                seen.append(devices.bacnet.priority_array("binary-value,2")[9])
        finally:
            plant.close()
        assert seen == [1.0, 0.0, 1.0, 0.0]  # active, inactive, ...: a change every tick
        assert devices.bacnet.priority_array("binary-value,2") == [None] * 16


def test_an_outdoor_air_point_is_the_weather_and_a_bad_one_is_no_fault(
        tmp_path: Path, campus_config: CampusConfig) -> None:
    """An outdoor-air AI in °F: the reading's ambient is it, marked measured (the leader's
    weather, docs/deploy.md); a NaN there falls back to the campus file's profile, and the
    building keeps following."""
    outdoor = {"name": "outdoor-air", "protocol": "bacnet", "object": "analog-input,20",
               "units": "degF"}
    zones = [{"name": "zone-1", "protocol": "bacnet", "object": "analog-input,1",
              "units": "degF"}]
    objects = BacnetObjects(zone_units="degF", zone_values=(77.0,), outdoor_air=104.0)
    with bms_devices(tmp_path, objects) as devices:
        plant = make_plant(devices, campus_config, outdoor_air=outdoor, zone_temperatures=zones)
        try:
            reading = plant.read(T0)
            assert reading.fault is None and reading.ambient_measured
            assert_allclose(reading.ambient_c, 40.0, atol=1e-4)  # 104 °F
            devices.bacnet.set("analog-input,20", math.nan)
            reading = plant.read(T0 + 5.0)
            assert reading.fault is None and not reading.ambient_measured
            assert reading.ambient_c == float(AmbientProfile.of_campus(campus_config)(T0 + 5.0))
        finally:
            plant.close()


def test_a_bms_that_clamps_our_write_is_a_clamp_not_an_override(
        tmp_path: Path, campus_config: CampusConfig, caplog: pytest.LogCaptureFixture) -> None:
    """The BMS runs the setpoint clamped to its own high limit 25.5 °C (over a 25.0 °C base,
    under the 2 °C the loop may add), our write kept in our slot.  Shedding pushes our write
    beyond it: that is said once, never an override over 10 minutes (no fault, our slot never
    relinquished, no flapping), the loop saturates at the clamp (its offset stays at +0.5 °C,
    our writes at most one rate step beyond it, once a minute when the clamp is re-tested), and
    an operator's write at priority 8 is still an override at the next tick."""
    objects = BacnetObjects(setpoint_limits=(18.0, 25.5))
    with bms_devices(tmp_path, objects) as devices:
        plant = make_plant(devices, campus_config)
        faults, slots, running = [], [], []
        try:
            with caplog.at_level(logging.INFO):
                for k in range(120):  # 10 minutes of 5 s ticks
                    t = T0 + 5.0 * k
                    faults.append(plant.read(t).fault)
                    plant.command_ramp(-0.5, t, 5.0)
                    slots.append(devices.bacnet.priority_array(SETPOINT)[9])
                    running.append(devices.bacnet.present_value(SETPOINT))
                assert plant.local.pi.output == pytest.approx(0.5, abs=1e-6)
                devices.bacnet.command(SETPOINT, 21.0, 8)  # the operator
                assert plant.read(T0 + 600.0).fault == "override"
        finally:
            plant.close()
    assert faults == [None] * 120, [f for f in faults if f]
    assert all(s is not None for s in slots), slots  # never relinquished: no flapping
    step = 0.5 / 60.0 * 5.0  # max_rate × the period
    assert max(running) == pytest.approx(25.5) and running[-1] == pytest.approx(25.5)
    assert 25.5 < max(s for s in slots if s is not None) <= 25.5 + step + 1e-5
    assert slots[-1] == pytest.approx(25.5, abs=step + 1e-5)
    clamps = [r.message for r in caplog.records if "a clamp, not an override" in r.message]
    assert len(clamps) == 1, clamps  # said once, though re-tested every minute
    asked = re.findall(r"holds 25\.5 where we wrote ([\d.]+)", clamps[0])
    assert asked and float(asked[0]) > 25.5, clamps[0]
    assert not [r for r in caplog.records if "relinquished priority 10, the BMS" in r.message]
