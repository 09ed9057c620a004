"""The prototype buildings and weather files a campus can be made of, by short name.

The models are the ASHRAE Standard 90.1-2019 prototype buildings (PNNL, Denver climate sizing)
and the weather files are TMY3 years, both shipped inside the installed ``pyenergyplus``
package (``pyenergyplus/data/model``, ``pyenergyplus/data/weather``); paths are resolved there,
never copied into this repository.

What is *not* in this table is read from the model itself:

- the conditioned zones and each one's cooling-setpoint schedule: from the IDF text, every
  ``ZoneControl:Thermostat`` (its zone, or each zone of its ``ZoneList``) and the cooling
  schedule of its ``ThermostatSetpoint:DualSetpoint`` (:func:`thermostats`);
- each zone's floor area: from the run, EnergyPlus's internal variables "Zone Floor Area" ×
  "Zone Multiplier" × "Zone List Multiplier" (``runner.py``): EnergyPlus computes the areas
  from the surfaces, which a text parser would have to repeat.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from deploy.energyplus import idf


class CatalogueError(ValueError):
    """An unknown short name or a model without what the runner needs."""


@dataclass(frozen=True)
class Prototype:
    name: str  # short name, e.g. "office_medium"
    file: str  # file name in pyenergyplus/data/model
    description: str


@dataclass(frozen=True)
class Weather:
    name: str  # short name, e.g. "denver"
    file: str  # file name in pyenergyplus/data/weather
    time_zone: str  # the IANA zone of the site: its standard offset maps EnergyPlus time to UTC


def _prototype(name: str, stem: str, description: str) -> Prototype:
    return Prototype(name, f"ASHRAE901_{stem}_STD2019_Denver.idf", description)


# Not here: OutPatientHealthCare (its water-coil autosizing fails in EnergyPlus 25.2: "Autosizing
# of heating coil UA failed"), and the apartment high-rise (230 zones: slow at one-minute steps).
PROTOTYPES: dict[str, Prototype] = {p.name: p for p in (
    _prototype("office_small", "OfficeSmall",
               "small office, 1 floor, packaged single-zone heat pumps"),
    _prototype("office_medium", "OfficeMedium",
               "medium office, 3 floors, packaged VAV with reheat"),
    _prototype("office_large", "OfficeLarge",
               "large office, 12 floors + basement, chillers and VAV"),
    _prototype("school_primary", "SchoolPrimary",
               "primary school, 1 floor, packaged VAV"),
    _prototype("school_secondary", "SchoolSecondary",
               "secondary school, 2 floors, VAV and chillers"),
    _prototype("hospital", "Hospital",
               "hospital, 5 floors + basement, chillers and VAV"),
    _prototype("hotel_large", "HotelLarge",
               "large hotel, 6 floors + basement, fan coils and VAV"),
    _prototype("hotel_small", "HotelSmall",
               "small hotel, 4 floors, PTACs and split systems"),
    _prototype("retail_standalone", "RetailStandalone",
               "stand-alone retail, 1 floor, packaged single-zone"),
    _prototype("retail_stripmall", "RetailStripmall",
               "strip mall, 1 floor, packaged single-zone"),
    _prototype("apartment_midrise", "ApartmentMidRise",
               "mid-rise apartments, 4 floors, split systems"),
    _prototype("warehouse", "Warehouse",
               "warehouse, 1 floor, office part cooled"),
)}

WEATHER: dict[str, Weather] = {w.name: w for w in (
    Weather("denver", "USA_CO_Denver-Aurora-Buckley.AFB.724695_TMY3.epw", "America/Denver"),
    Weather("golden", "USA_CO_Golden-NREL.724666_TMY3.epw", "America/Denver"),
    Weather("boulder", "USA_CO_Boulder-Broomfield-Jefferson.County.AP.724699_TMY3.epw",
            "America/Denver"),
    Weather("las_vegas", "USA_NV_Las.Vegas-McCarran.Intl.AP.723860_TMY3.epw",
            "America/Los_Angeles"),
    Weather("phoenix", "USA_AZ_Phoenix-Sky.Harbor.Intl.AP.722780_TMY3.epw", "America/Phoenix"),
    Weather("fresno", "USA_CA_Fresno.Air.Terminal.723890_TMY3.epw", "America/Los_Angeles"),
    Weather("san_francisco", "USA_CA_San.Francisco.Intl.AP.724940_TMY3.epw",
            "America/Los_Angeles"),
    Weather("tampa", "USA_FL_Tampa.Intl.AP.722110_TMY3.epw", "America/New_York"),
    Weather("miami", "USA_FL_Miami.Intl.AP.722020_TMY3.epw", "America/New_York"),
    Weather("orlando", "USA_FL_Orlando.Intl.AP.722050_TMY3.epw", "America/New_York"),
    Weather("chicago", "USA_IL_Chicago-OHare.Intl.AP.725300_TMY3.epw", "America/Chicago"),
    Weather("oklahoma_city", "USA_OK_Oklahoma.City-Will.Rogers.World.AP.723530_TMY3.epw",
            "America/Chicago"),
    Weather("newark", "USA_NJ_Newark.Intl.AP.725020_TMY3.epw", "America/New_York"),
    Weather("dulles", "USA_VA_Sterling-Washington.Dulles.Intl.AP.724030_TMY3.epw",
            "America/New_York"),
)}


def data_dir() -> Path:
    """``pyenergyplus/data`` of the installed package."""
    # lazy import: the EnergyPlus package is an optional extra; the catalogue's names and
    # the IDF helpers work without it
    import pyenergyplus

    return Path(pyenergyplus.__file__).resolve().parent / "data"


def prototype(name: str) -> Prototype:
    try:
        return PROTOTYPES[name]
    except KeyError:
        raise CatalogueError(f"unknown prototype {name!r} (known: {', '.join(PROTOTYPES)})"
                             ) from None


def weather(name: str) -> Weather:
    try:
        return WEATHER[name]
    except KeyError:
        raise CatalogueError(f"unknown weather {name!r} (known: {', '.join(WEATHER)})"
                             ) from None


def model_path(name: str) -> Path:
    path = data_dir() / "model" / prototype(name).file
    if not path.is_file():
        raise CatalogueError(f"{name}: {path} is not in the installed pyenergyplus")
    return path


def weather_path(name: str) -> Path:
    path = data_dir() / "weather" / weather(name).file
    if not path.is_file():
        raise CatalogueError(f"{name}: {path} is not in the installed pyenergyplus")
    return path


@dataclass(frozen=True)
class Thermostat:
    """One conditioned zone: the zone's name, its own cooling-setpoint schedule's and (a dual
    setpoint) its heating-setpoint schedule's."""

    zone: str
    cooling_schedule: str
    heating_schedule: str | None = None


def thermostats(text: str) -> list[Thermostat]:
    """The cooled zones of an IDF: each ``ZoneControl:Thermostat`` zone (a ``ZoneList``
    expanded) with the cooling schedule of its ``ThermostatSetpoint:DualSetpoint`` or
    ``:SingleCooling``; a heating-only thermostat (stairs, vestibules) is not a cooled zone.
    CatalogueError if none is left."""
    objects = idf.parse(text)
    lists = {o.field(0).lower(): [f for f in o.fields[1:] if f]
             for o in idf.of_kind(objects, "ZoneList")}
    cooling_of = {("thermostatsetpoint:dualsetpoint", o.field(0).lower()): o.field(2)
                  for o in idf.of_kind(objects, "ThermostatSetpoint:DualSetpoint")}
    cooling_of |= {("thermostatsetpoint:singlecooling", o.field(0).lower()): o.field(1)
                   for o in idf.of_kind(objects, "ThermostatSetpoint:SingleCooling")}
    heating_of = {("thermostatsetpoint:dualsetpoint", o.field(0).lower()): o.field(1)
                  for o in idf.of_kind(objects, "ThermostatSetpoint:DualSetpoint")}
    found: list[Thermostat] = []
    for control in idf.of_kind(objects, "ZoneControl:Thermostat"):
        target = control.field(1)
        pairs = list(zip(control.fields[3::2], control.fields[4::2], strict=False))
        key = next(((kind.lower(), name.lower()) for kind, name in pairs
                    if (kind.lower(), name.lower()) in cooling_of), None)
        if key is None:
            continue  # heating only (stairs, vestibules): not a cooled zone
        for zone in lists.get(target.lower(), [target]):
            found.append(Thermostat(zone, cooling_of[key], heating_of.get(key)))
    if not found:
        raise CatalogueError("the model has no cooling thermostat: no conditioned zone")
    return found
