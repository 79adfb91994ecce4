"""The energy account's contact dissipation by contact type (docs/model.md section 6.3): the
run attributes that hold it and the table ``granchain show RUN_ID`` prints.

Each level splits the dissipation of its normal dashpots, tangential dashpots (with the
springs' stiffness-change loss) and sliding over the contact types (models.base.
CONTACT_TYPES) where it accumulates the totals (core.by_contact), at the last energy sample:
the split sums to the last value of ``energy_dissipated`` (chain1d) or of
``energy_dissipated_normal`` / ``_tangential`` / ``_sliding`` (2-D levels), to rounding.
Stored as run attributes ``meta_dissipated_<channel>_<contact type>_J`` (docs/store.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, MutableMapping

import numpy as np

from granchain.assembly import CONTACT_TYPES
from granchain.core.structs import DISSIPATION_CHANNELS
from granchain.histories import DEM2D, channel_totals

# the energy history each channel splits, on the 2-D levels (chain1d: energy_dissipated,
# normal dashpots only): the histories declared with ``splits`` (granchain.histories)
CHANNEL_TOTALS = channel_totals(DEM2D)
_ATTR_PREFIX = "meta_"


def key(channel: str, contact: str) -> str:
    """The RunResult.meta key of one entry of the split (stored with the prefix meta_)."""
    return f"dissipated_{channel}_{contact}_J"


def by_contact_meta(split: np.ndarray, channels: tuple[str, ...] = DISSIPATION_CHANNELS
                    ) -> dict[str, float]:
    """RunResult.meta entries of a split (rows ``channels``, columns CONTACT_TYPES); a NaN
    entry (a contact type the level does not have) is left out."""
    split = np.atleast_2d(np.asarray(split, dtype=float))
    return {key(channel, contact): float(split[r, c])
            for r, channel in enumerate(channels)
            for c, contact in enumerate(CONTACT_TYPES) if math.isfinite(split[r, c])}


def split_of(attrs: Mapping[str, object]) -> dict[str, dict[str, float]]:
    """channel -> contact type -> J from a run's stored attributes (what the run has)."""
    out: dict[str, dict[str, float]] = {}
    for channel in DISSIPATION_CHANNELS:
        for contact in CONTACT_TYPES:
            value = attrs.get(_ATTR_PREFIX + key(channel, contact))
            if value is not None:
                out.setdefault(channel, {})[contact] = float(value)
    return out


def format_by_contact(attrs: MutableMapping[str, object]) -> str:
    """The split as ``show`` prints it (mJ, a row per channel, a column per contact type and
    their sum, ending in a newline), taking its attributes out of ``attrs``; "" for a run
    stored without it."""
    split = split_of(attrs)
    for channel in DISSIPATION_CHANNELS:
        for contact in CONTACT_TYPES:
            attrs.pop(_ATTR_PREFIX + key(channel, contact), None)
    if not split:
        return ""
    width = max(len(c) for c in CONTACT_TYPES) + 2
    lines = ["dissipated by contact type (mJ):",
             "  " + " " * 12 + "".join(f"{c:>{width}}" for c in (*CONTACT_TYPES,
                                                                     "sum"))]
    for channel, row in split.items():
        cells = [f"{row[c] * 1e3:>{width}.6g}" if c in row else f"{'-':>{width}}"
                 for c in CONTACT_TYPES]
        total = math.fsum(row.values()) * 1e3
        lines.append(f"  {channel:<12}" + "".join(cells) + f"{total:>{width}.6g}")
    return "\n".join(lines) + "\n"
