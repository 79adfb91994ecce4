"""The contact roles of the per-role contact keys (``contact.alpha_n.steel_guide``...) and a
per-role value: below the scene (which declares the keys) and the assembly (which reads
them), so that both take one definition."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

CONTACT_ROLES = ("steel_steel", "steel_guide")
# the roles by the contact type they are (whatever the materials): the same keys, the same
# run ids (config: contact.alpha_n.bead_guide is contact.alpha_n.steel_guide)
ROLE_ALIASES = {"bead_bead": "steel_steel", "bead_guide": "steel_guide"}


@dataclass(frozen=True)
class RoleValues:
    """A per-role value of a contact key whose roles differ (one float when they agree, so a
    map of equal values shares the run id of the scalar)."""

    steel_steel: float
    steel_guide: float


def of_role(value: float | RoleValues, role: str) -> float:
    """The value of a per-role contact key for ``role`` (CONTACT_ROLES)."""
    return float(getattr(value, role)) if isinstance(value, RoleValues) else float(value)


def role_value(value: Any, role: str) -> Any:
    """``of_role`` for a key whose values are not numbers (a name, or None for auto)."""
    return getattr(value, role) if isinstance(value, RoleValues) else value
