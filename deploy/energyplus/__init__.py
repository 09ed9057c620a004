"""An EnergyPlus building behind the virtual BMS: ASHRAE 90.1 prototypes run through the
EnergyPlus runtime API (docs/energyplus.md)."""
