"""The point list (TOML) of a virtual BMS, rendered for the ports of one run.

``deploy/points/example.toml`` is the template for a real building; this renders the same schema
(``edge_agent.bms.points`` validates it) for a ``deploy/virtual_bms/device.py`` on loopback, so the
launcher and the tests point each agent at its own building's device.
"""

from __future__ import annotations

from dataclasses import dataclass

from deploy.virtual_bms.physics import thermostat_for
from edge_agent.bms.tuning import eq1_kick_kw_per_c, setpoint_loop_tuning
from edge_agent.config.campus import BuildingConfig
from edge_agent.core.thermal import BuildingParameters

DR_PRIORITY = 10  # the agent writes only here; the operator's manual override is 8
MAX_RATE = "1 degC/min"  # K_p·rate ≥ ū for every Table 1 building (the fleet, not the
# setpoint's rate, limits how fast the power can follow)
# The agent's local loop, tuned as a commissioning bump test would: the thermostat sheds K_p kW
# per °C of setpoint at once, so gain = LOOP_SHARE/K_p removes that share of a power error per
# period, and the integral the rest within about two periods.  (Tuned on the steady-state
# sensitivity n/(ηR) instead, the loop gain is K_p·ηR/n = 3…9 and the power limit-cycles at
# the ramp limit around the reference.)
LOOP_SHARE = 0.5
INTEGRAL_TIME = "10 s"
# An EnergyPlus building is not the agent's model: its meter is a minute's mean, read about
# half a minute behind (docs/energyplus.md, "Pacing"), and its thermostat kicks.  Its loop is
# tuned by the rule of edge_agent/bms/tuning.py from the commissioned row.
ENERGYPLUS_METER_PERIOD_S = 60.0
ENERGYPLUS_DEAD_TIME_S = 100.0  # the minute's mean (30 s), one EnergyPlus step (60 s), the tick


@dataclass(frozen=True)
class BmsEndpoints:
    """Where one building's virtual BMS listens, and the agent's own BACnet binding."""

    bacnet_port: int
    device_instance: int
    agent_bacnet_port: int
    modbus_port: int
    host: str = "127.0.0.1"
    word_order: str = "big"

    @property
    def bacnet_address(self) -> str:
        return f"{self.host}/32:{self.bacnet_port}"

    @property
    def agent_bacnet_address(self) -> str:
        return f"{self.host}/32:{self.agent_bacnet_port}"


def _fmt(value: float) -> str:
    return f"{value:g}"


HEARTBEAT_POINTS = {  # the virtual BMS's --heartbeat → the point list's [heartbeat] lines
    "commandable": 'object = "analog-value,2"',
    "plain": 'object = "analog-value,2"\npriority_array = false',
    "binary": 'object = "binary-value,2"'}


def outdoor_air_table(degrees: str) -> str:
    """The ``[outdoor_air]`` table of the BMS's outdoor-air sensor AI 3."""
    return f"""
[outdoor_air]
name = "outdoor-air"
protocol = "bacnet"
object = "analog-input,3"
units = "{degrees}"
"""


def loop_tuning(building: BuildingConfig, energyplus: bool) -> tuple[float, str, str, str]:
    """(gain, integral_time, where they come from, further [actuator] lines) of the local
    loop: the eq. (1) virtual BMS's, or an EnergyPlus building's (above)."""
    params = BuildingParameters.from_config([building])
    if not energyplus:
        return (LOOP_SHARE / thermostat_for(params).gain_kw_per_c, INTEGRAL_TIME, "bump test",
                "")
    kw_per_c = float(params.kw_per_kelvin[0])
    tuning = setpoint_loop_tuning(
        eq1_kick_kw_per_c(kw_per_c, float(params.time_constant[0]), ENERGYPLUS_METER_PERIOD_S),
        ENERGYPLUS_DEAD_TIME_S)
    # its staged DX and once-a-minute meter: the controller takes the loop's reference, and the
    # offset starts from what the row says the settled building sheds per °C
    cascade = ('controller_power = "reference"\n'
               f'feedforward = "{kw_per_c:.4g} kW/degC"  # the commissioned row\'s 1/g\n')
    return (tuning.gain_c_per_kw, f"{tuning.integral_time_s:.0f} s",
            "the commissioned row's kick, edge_agent/bms/tuning.py", cascade)


def render_point_list(building: BuildingConfig, endpoints: BmsEndpoints,
                      heartbeat_timeout_s: float, fahrenheit: bool = False,
                      power_via: str = "modbus", heartbeat: str = "commandable",
                      outdoor_air: bool = False, energyplus: bool = False) -> str:
    """The POINTS.md point list of ``building`` on ``endpoints``: zone temperature AI 1,
    setpoint AV 1 (offset within ±Δθ of the campus file), heartbeat AV 2, power on Modbus
    input registers 0–1 (FLOAT32, kW) or ``power_via="bacnet"`` on AI 10; ``outdoor_air``:
    the BMS's outdoor-air sensor AI 3 too (the weather of an EnergyPlus building);
    ``energyplus``: the local loop tuned for an EnergyPlus building (above)."""
    degrees = "degF" if fahrenheit else "degC"
    gain, integral_time, basis, cascade = loop_tuning(building, energyplus)
    tolerance = float(building.comfort_tolerance) * (1.8 if fahrenheit else 1.0)
    if power_via == "modbus":
        meter = f"""[power_meter]
name = "main-meter"
protocol = "modbus"
register = 0
register_kind = "input"
data_type = "float32"
word_order = "{endpoints.word_order}"
byte_order = "big"
scale = 1.0
units = "kW"
"""
    elif power_via == "bacnet":
        meter = """[power_meter]
name = "main-meter"
protocol = "bacnet"
object = "analog-input,10"
units = "kW"
"""
    else:
        raise ValueError(f"power_via must be 'modbus' or 'bacnet'; got {power_via!r}")
    rate = MAX_RATE if not fahrenheit else "1.8 degF/min"
    outdoor = outdoor_air_table(degrees) if outdoor_air else ""
    return f"""# Point list of {building.id}: a virtual BMS (deploy/virtual_bms/device.py).
schema_version = 1
building = "{building.id}"

[bacnet]
address = "{endpoints.bacnet_address}"
device_instance = {endpoints.device_instance}
local_address = "{endpoints.agent_bacnet_address}"
timeout = "1 s"

[modbus]
host = "{endpoints.host}"
port = {endpoints.modbus_port}
unit_id = 1
timeout = "1 s"

[[zone_temperatures]]
name = "zone-1"
protocol = "bacnet"
object = "analog-input,1"
units = "{degrees}"
weight = 1.0
{outdoor}
{meter}
[actuator]
name = "zone-setpoint"
kind = "setpoint-offset"
protocol = "bacnet"
object = "analog-value,1"
priority = {DR_PRIORITY}
units = "{degrees}"
max_offset = "{_fmt(tolerance)} {degrees}"
max_rate = "{rate}"
gain = {gain:.6g}                       # degC of offset per kW of power error ({basis})
integral_time = "{integral_time}"
{cascade}
[heartbeat]
name = "dr-heartbeat"
protocol = "bacnet"
{HEARTBEAT_POINTS[heartbeat]}
timeout = "{_fmt(heartbeat_timeout_s)} s"
"""
