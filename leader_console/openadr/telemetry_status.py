"""``TELEMETRY_STATUS``: whether each building is online, and whether its control is manually
overridden, one resource per building (OpenADR 2.0b ``oadrPayloadResourceStatus``).

The VEN offers the report in its ``oadrRegisterReport`` (one data point ``r_id``
``<campus>-<building>-status`` per building, ``reportDataSource`` ``resourceID`` = the
building: the same resources as the availability opts) and sends it as the VTN's
``oadrCreateReport`` asks (openleadr samples it at the granularity asked, 1 s to 1 h). The
values come from the buildings' published states (``dr/<campus>/<building>/state``, read
through the console's link as ``status`` reads them):

* ``oadrOnline``: a state of the building arrived within :func:`stale_after_s` (three
  control periods of wall time, at least 10 s);
* ``oadrManualOverride``: online, and its state's ``fault`` is ``override`` (its BMS's
  operator wrote above the DR agent's priority: the building has stopped following).

openleadr 0.5 writes report payloads as ``payloadFloat`` only, so the status report's
``oadrUpdateReport`` is rendered by :data:`STATUS_REPORT_TEMPLATE`, added to openleadr's
templates under its own name by :func:`register_template` (the message is then signed, or
not, exactly as openleadr signs its own). Importing this module costs openleadr's import:
only the 2.0b client imports it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from openleadr import messaging

from leader_console.campus.link import CampusView

STATUS_TEMPLATE_NAME = "campusStatusUpdateReport.xml"
MIN_STALE_S = 10.0  # wall s
STALE_PERIODS = 3


@dataclass(frozen=True)
class BuildingStatus:
    online: bool
    manual_override: bool

    def as_payload(self) -> dict[str, bool]:
        return {"online": self.online, "manual_override": self.manual_override}


def stale_after_s(step_s: float, time_scale: float) -> float:
    """Wall seconds after which a building not heard from is offline."""
    return max(MIN_STALE_S, STALE_PERIODS * step_s / time_scale)


def building_status(view: CampusView, building: str, stale_s: float,
                    now_s: float | None = None) -> BuildingStatus:
    """The status of ``building`` from the newest state the campus link holds."""
    now_s = time.time() if now_s is None else now_s
    with view.lock:
        state = view.states.get(building)
        arrived = view.arrived.get(building)
    online = state is not None and arrived is not None and now_s - arrived <= stale_s
    return BuildingStatus(online, online and state is not None and state.fault == "override")


def status_r_id(campus: str, building: str) -> str:
    return f"{campus}-{building}-status"


def is_status(value: Any) -> bool:
    """Whether a stored report value is a resource status (else a float reading)."""
    return isinstance(value, dict) and set(value) == {"online", "manual_override"}


STATUS_REPORT_TEMPLATE = """\
<oadr:oadrSignedObject xmlns:oadr="http://openadr.org/oadr-2.0b/2012/07" \
xmlns:pyld="http://docs.oasis-open.org/ns/energyinterop/201110/payloads" oadr:Id="oadrSignedObject">
  <oadr:oadrUpdateReport ei:schemaVersion="2.0b" \
xmlns:ei="http://docs.oasis-open.org/ns/energyinterop/201110">
    <pyld:requestID>{{ request_id }}</pyld:requestID>
    <oadr:oadrReport xmlns:xcal="urn:ietf:params:xml:ns:icalendar-2.0">
      <xcal:dtstart><xcal:date-time>{{ dtstart|datetimeformat }}</xcal:date-time></xcal:dtstart>
      <strm:intervals xmlns:strm="urn:ietf:params:xml:ns:icalendar-2.0:stream">
        {% for interval in intervals %}
        <ei:interval>
          <xcal:dtstart><xcal:date-time>{{ interval.dtstart|datetimeformat }}</xcal:date-time>\
</xcal:dtstart>
          <oadr:oadrReportPayload>
            <ei:rID>{{ interval.r_id }}</ei:rID>
            <oadr:oadrPayloadResourceStatus>
              <oadr:oadrOnline>{{ interval.online|booleanformat }}</oadr:oadrOnline>
              <oadr:oadrManualOverride>{{ interval.manual_override|booleanformat }}\
</oadr:oadrManualOverride>
            </oadr:oadrPayloadResourceStatus>
          </oadr:oadrReportPayload>
        </ei:interval>
        {% endfor %}
      </strm:intervals>
      <ei:eiReportID>{{ report_id }}</ei:eiReportID>
      <ei:reportRequestID>{{ report_request_id }}</ei:reportRequestID>
      <ei:reportSpecifierID>{{ report_specifier_id }}</ei:reportSpecifierID>
      <ei:reportName>TELEMETRY_STATUS</ei:reportName>
      <ei:createdDateTime>{{ created|datetimeformat }}</ei:createdDateTime>
    </oadr:oadrReport>
    <ei:venID>{{ ven_id }}</ei:venID>
  </oadr:oadrUpdateReport>
</oadr:oadrSignedObject>
"""


class _WithStatusTemplate:
    """openleadr's template loader, which also knows :data:`STATUS_TEMPLATE_NAME` (a jinja2
    loader by its one method, ``load``)."""

    def __init__(self, loader: Any) -> None:
        self.loader = loader

    def load(self, environment: Any, name: str, variables: Any = None) -> Any:
        if name == STATUS_TEMPLATE_NAME:
            return environment.from_string(STATUS_REPORT_TEMPLATE, variables)
        return self.loader.load(environment, name, variables)


def register_template() -> None:
    """Add :data:`STATUS_REPORT_TEMPLATE` to openleadr's message templates (once)."""
    if not isinstance(messaging.TEMPLATES.loader, _WithStatusTemplate):
        messaging.TEMPLATES.loader = _WithStatusTemplate(messaging.TEMPLATES.loader)
