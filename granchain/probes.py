"""Force probes (config ``sensors:``, docs/model.md "Force probes"): where a run records a
normal force besides the striker's, each probe's history and its derived values.

A probe is a ``scene.Probe``: ``wall`` (today's sensor: its history is ``sensor_force``, so
it adds no dataset), ``contact`` k (the normal force between beads k and k + 1) or ``bead`` k
(inside bead k, as an embedded sensor reads it: the mean of its two contacts' normal
forces). Beads are numbered 1..N from the striker end. Every level numbers its contacts the
same way, c = 0 the striker on bead 1, c = k between beads k and k + 1, c = N bead N on the
sensor (core/structs.py), so ``contact`` k reads contact c = k and ``bead`` k contacts k - 1
and k.

The probes other than the wall share one history, ``probe_force`` (samples x probes, in
``sensors:`` order, on the time base ``t``), written only when there is one. Every level
stores every contact's normal force (``contact_forces``, c = 0..N on ``t``), and each level
computes ``probe_force`` from it (``probe_forces``): a contact probe's column is a copy of
its contact's, kept so that each probe table row names its own history and a bead probe's
mean has one. Each probe's
derived values (peak, its time, arrival, window, ∫F dt, Ψ̄, preload) are a row of the run's
probe table (the store's ``probes`` dataset), computed by granchain.quantities' own
definitions on the probe's force, with Ψ̄ taken with the probe's own contact's Hertz
coefficient (``quantities.probe_hertz``): granchain.quantities.probe_table.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from granchain.scene import WALL_PROBE, Probe, Scene

# the probe history (declared, with its unit and time base, in granchain.histories) and the
# probe table
PROBE_HISTORY = "probe_force"
PROBE_TABLE = "probes"  # the run's dataset
PROBE_TABLE_DIGEST = "probes_sha256"  # the run attribute that covers it (its bytes' SHA-256)
WALL_HISTORY = "sensor_force"


def extra_probes(scene: Scene) -> tuple[Probe, ...]:
    """The probes that have a column of ``probe_force`` (every one but the wall), in order."""
    return tuple(p for p in getattr(scene, "sensors", (WALL_PROBE,)) if p != WALL_PROBE)


def has_probes(scene: Scene) -> bool:
    """Whether the run records anything for its probes (the default [wall] does not)."""
    return bool(extra_probes(scene))


def contacts_of(probe: Probe, bead_count: int) -> tuple[int, ...]:
    """The contacts c (0..N, the levels' numbering) whose normal force ``probe`` reads."""
    if probe.place == "wall":
        return (bead_count,)
    if probe.place == "contact":
        return (probe.index,)
    return (probe.index - 1, probe.index)


def add_probe_history(scene: Scene, output: dict, forces: np.ndarray) -> None:
    """``output[PROBE_HISTORY]`` from a level's every-contact record ``forces`` (samples x
    contacts c = 0..N), where the scene has probes besides the wall (every level's)."""
    if has_probes(scene):
        output[PROBE_HISTORY] = probe_forces(scene, np.arange(forces.shape[1]), forces)


def probe_forces(scene: Scene, contacts: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """``probe_force`` (samples x extra probes) from ``forces``, whose column j is the normal
    force of contact ``contacts[j]``: a contact probe's column copied, a bead probe's the
    mean 0.5 (F_{k-1} + F_k)."""
    column = {int(c): j for j, c in enumerate(contacts)}
    n = scene.beads.count
    out = np.empty((forces.shape[0], len(extra_probes(scene))))
    for j, probe in enumerate(extra_probes(scene)):
        cs = contacts_of(probe, n)
        if len(cs) == 1:
            out[:, j] = forces[:, column[cs[0]]]
        else:
            out[:, j] = 0.5 * (forces[:, column[cs[0]]] + forces[:, column[cs[1]]])
    return out


def history_name(probe: Probe, scene: Scene) -> str:
    if probe == WALL_PROBE:
        return WALL_HISTORY
    return f"{PROBE_HISTORY}[{extra_probes(scene).index(probe)}]"


def table_digest(table: np.ndarray) -> str:
    """What the run attribute PROBE_TABLE_DIGEST holds: SHA-256 of the table's fields (name
    and type, without the metadata HDF5 adds to text fields) and its bytes, so the run's
    digest covers the table."""
    fields = [(name, table.dtype[name].str) for name in table.dtype.names]
    blob = json.dumps(fields).encode() + b"\n" + np.ascontiguousarray(table).tobytes()
    return hashlib.sha256(blob).hexdigest()


def table_rows(table: np.ndarray) -> list[dict]:
    """The table as plain rows (text decoded), for show and the report."""
    out = []
    for row in table:
        out.append({name: (row[name].decode() if isinstance(row[name], bytes)
                           else row[name].item()) for name in table.dtype.names})
    return out
