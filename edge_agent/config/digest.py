"""One campus file everywhere: a short digest of the campus's values, carried by every message.

Each host reads its own copy of the campus file; a stale or edited copy on one host would fail
silently (its agent would control its building with other parameters, or another graph).  Every
message therefore carries ``campus_digest``: the first 16 hex digits of the SHA-256 of the
*validated* campus (``CampusConfig`` dumped as canonical JSON, SI values after unit
conversion), so comments, layout and the spelling of units do not matter, every value does.
A receiver that knows its own digest rejects a message with another one under the reason
``campus`` (counted, and logged once per sender) — docs/keys.md, docs/failsafe.md.
"""

from __future__ import annotations

import hashlib
import json

from edge_agent.config.campus import CampusConfig

DIGEST_HEX = 16  # 64 bits: a collision between two versions of one file is not a concern
# building fields added since the digest's first release, with the value that means "as
# before": left out of the digest at that value, so that a campus upgraded one host at a time
# keeps one digest while its file does not use them
ADDED_BUILDING_FIELDS = {"setpoint_reach": 1.0}


def campus_digest(campus: CampusConfig) -> str:
    values = campus.model_dump(mode="json")
    for building in values["buildings"]:
        for name, default in ADDED_BUILDING_FIELDS.items():
            if building.get(name) == default:
                del building[name]
    canonical = json.dumps(values, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode()).hexdigest()[:DIGEST_HEX]
