"""Column-name alias table and header mapping (``docs/design/session-data.md``, "Column names").

Names are matched case-, space- and underscore-insensitively. Columns of the
hand controller (``_H`` suffix, or the hand's ``Cl_cl``/``Op_op`` effort and
threshold columns) belong to the hand group and are never mapped to an elbow
field. Only mapped columns survive parsing, so identifiers kept in other
columns (device serials, MAC addresses, ...) are dropped.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

# canonical field -> accepted names, as documented
ALIASES: dict[str, tuple[str, ...]] = {
    "time_s": ("time", "t", "time_s", "timestamp"),
    "angle_deg": ("angle", "angle_deg", "pose", "joint_position", "motor_angle"),
    "biceps_effort": ("biceps", "biceps_effort", "bicep_effort", "bi_cl_effort", "e_b"),
    "triceps_effort": ("triceps", "triceps_effort", "tricep_effort", "tr_op_effort", "e_t"),
    "biceps_threshold": ("biceps_threshold", "bi_th", "biceps_e_t", "bi_cl_e_t", "et_b"),
    "triceps_threshold": ("triceps_threshold", "tri_th", "triceps_e_t", "tr_op_e_t", "et_t"),
    "task": ("task",),
    "episode": ("episode",),
    "biceps_gain": ("biceps_gain", "bicep_gain", "bi_gain", "gb"),
    "triceps_gain": ("triceps_gain", "tricep_gain", "tri_gain", "gt"),
    "device_type": ("device_type",),
    # interaction-force sensors and the annotations derived from them: optional
    # per-sample channels (models.episode.CHANNELS), never required
    "daq_0": ("daq_0", "daq_value_0"),
    "daq_1": ("daq_1", "daq_value_1"),
    "intention": ("intention",),
    "fighting": ("fighting",),
    "tuning_needed": ("tuning_needed", "tune_needed"),
}

REQUIRED = ("time_s", "angle_deg", "biceps_effort", "triceps_effort")
THRESHOLDS = ("biceps_threshold", "triceps_threshold")
NUMERIC = (*REQUIRED, *THRESHOLDS, "biceps_gain", "triceps_gain")
TEXT = ("task", "episode", "device_type", "intention", "fighting", "tuning_needed")


def normalize(name: str) -> str:
    """Lower-case, without spaces, underscores, quotes or a BOM."""
    return re.sub(r"[\s_\"'\ufeff]+", "", name).lower()


_LOOKUP: dict[str, str] = {normalize(a): f for f, names in ALIASES.items() for a in names}

_HAND_SUFFIX = re.compile(r"[_\s]H\s*$")
_ELBOW_SUFFIX = re.compile(r"[_\s]E\s*$")
_HAND_PREFIXES = ("clcl", "opop")


def is_hand_column(name: str) -> bool:
    return bool(_HAND_SUFFIX.search(name)) or normalize(name).startswith(_HAND_PREFIXES)


def lookup(name: str) -> str | None:
    """The canonical field a header name maps to, or None."""
    f = _LOOKUP.get(normalize(name))
    if f is None and _ELBOW_SUFFIX.search(name):
        # e.g. ``pose_E``: an elbow-group column named like the plain field
        f = _LOOKUP.get(normalize(_ELBOW_SUFFIX.sub("", name)))
    return f


@dataclass
class HeaderMap:
    fields: dict[str, int] = field(default_factory=dict)  # canonical field -> column index
    names: list[str] = field(default_factory=list)  # header names as written
    hand: list[int] = field(default_factory=list)
    unmapped: list[int] = field(default_factory=list)
    duplicates: list[tuple[str, int, int]] = field(
        default_factory=list
    )  # (field|name, first, second)

    def column(self, f: str) -> str:
        """The header name (as written) of a mapped field, for messages."""
        i = self.fields.get(f)
        return self.names[i] if i is not None else f


def map_header(names: list[str]) -> HeaderMap:
    hm = HeaderMap(names=names)
    seen_names: dict[str, int] = {}
    for i, raw in enumerate(names):
        name = raw.strip()
        if not name:
            continue  # e.g. a trailing delimiter: nothing to map, nothing to warn about
        if is_hand_column(name):
            hm.hand.append(i)
            continue
        key = name.lower()
        if key in seen_names:
            hm.duplicates.append((name, seen_names[key], i))
            continue
        seen_names[key] = i
        f = lookup(name)
        if f is None:
            hm.unmapped.append(i)
        elif f in hm.fields:
            hm.duplicates.append((f, hm.fields[f], i))
        else:
            hm.fields[f] = i
    return hm
