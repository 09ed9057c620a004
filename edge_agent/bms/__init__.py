"""A real building's BMS behind the ``Plant`` protocol: its point list, BACnet/IP and Modbus TCP
clients, the local loop that turns the controller's ramp into setpoint or demand-limit writes,
and the fail-safes (heartbeat, relinquish, override).  Imported only with ``--plant bms``
(``docs/integrator.md``)."""
