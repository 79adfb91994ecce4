"""Issue 26 item 5's study (docs/validation.md, "f. The study in three dimensions"): the rig
in the four-tube holder at the dem3d-fe level against the measurements of Yang, Dunatunga &
Daraio (2012), mechanism by mechanism, a calibration of at most three keys, and predictions
at the offsets the repository has no data for. The measurements, the scenes they fix, the
tables' and the prediction's machinery are the 2-D study's (benchmarks/validation_study.py);
this file names what differs: the models, the fitted keys and their bounds.

Steps (each resumable: every scene set is a ``granchain sweep`` into its own store under
results/validation/3d/, which runs only what the store still lacks; budget on 2 cores,
docs/validation.md section f):

* ``attribution``: at Delta = 40.5 mm (and the straight partners), the 3-D full model
  (configs/rig3d.yaml), each of the holder's mechanisms switched off alone from it, and
  switched on alone from the rig's model held in the plane, all on dem3d-fe; the 2-D full
  model (configs/rig.yaml at dem-fe) beside them: docs/validation/3d/attribution.*.
* ``escape``: configs/rig3d.yaml (free tubes) over the paper's matrix at the curved offsets:
  which strikers' chains stay in the holder and which pass between a side's spreading tubes
  (the run fails: docs/validity.md, "The 3-D holder"): docs/validation/3d/escape.md.
* ``spread``: the run-to-run spread of the data scenes' quantities (analysis.replicas, impact
  speeds 1e-4 apart), which the prediction's deflection uncertainty takes.
* ``calibrate``: on the 3-D model with its tubes held in their planes (``held_text``: in
  free tubes the heavy striker's data scene leaves the holder), stage 1, the straight
  chain's data fit the steel contacts' damping; stage 2, with it fixed, all the data fit the
  top slider's force and the holder's fit (the interference): configs/calibrated3d.yaml.
* ``compare``: ``granchain compare`` of the 3-D models' stores with the data.
* ``slice`` (the tied holder's): the fit's cost along the clearance, the other keys as
  fitted: clearance_slice.md.
* ``prediction``: configs/calibrated3d.yaml over the paper's full matrix: the energy ratio and
  maximum deflection at Delta = 11.4 and 24.1 mm and the straight chain's peak force and
  impulse at every striker, with the fit's covariance propagated:
  docs/validation/3d/prediction_calibrated3d.*.

With ``--holder tied`` the same steps (but the escape map) on the holder whose side pairs are
tied (docs/validation.md section f.6): configs/rig3d.yaml plus one tie per side (TIES: an
assumed stiffness, not fitted: docs/model.md section 15.15), the attribution's variants
against that full model, the calibration on it with its tubes free and the clearance's
range reaching a loose fit, the prediction with the assumptions no fitted key covers beside
it (``step_assumptions``), into results/validation/3d/tied/, docs/validation/3d/tied/
and configs/calibrated3d_tied.yaml.

    .venv/bin/python benchmarks/validation_study3d.py [--steps attribution,escape,calibrate,
        spread,compare,prediction] [--holder untied|tied] [--workers 2] [--tables-only]
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import validation_study as study
from validation_study import ROOT, Variant

from granchain.store import open_store
from granchain.validation.compare import compare_with_data

RIG3D = ROOT / "configs/rig3d.yaml"
CALIBRATED3D = ROOT / "configs/calibrated3d.yaml"
STORES = study.STORES / "3d"
OUT = study.OUT / "3d"

# the holder's mechanisms (configs/rig3d.yaml's header), as the keys that switch them
LEVEL = ["solver.model=dem3d-fe"]
IN_PLANE = ["guides.out_of_plane=fixed"]
FREE = ["guides.out_of_plane=free"]
PERFECT = ["beads.out_of_plane.amplitude=0"]
IMPERFECT = ["beads.out_of_plane.amplitude=10 um"]
NO_FIT = ["guides.clearance=0"]
FIT = ["guides.clearance=-10 um"]
HERTZ = ["contact.normal_law.steel_steel=hertz"]
THORNTON = ["contact.normal_law.steel_steel=thornton"]
# the rig's model held in the bending plane, on dem3d-fe: configs/rig.yaml's physics
IN_PLANE_RIG = LEVEL + IN_PLANE + PERFECT + NO_FIT + HERTZ

VARIANTS = [
    Variant("rig-dem-fe", "full 2-D model (rig.yaml, dem-fe)", study.RIG, [], "paper"),
    Variant("in-plane", "rig in the plane (dem3d-fe)", RIG3D, IN_PLANE_RIG, "paper"),
    Variant("in-plane+free", "+ tubes free out of the plane", RIG3D,
            LEVEL + FREE + PERFECT + NO_FIT + HERTZ, "on"),
    Variant("in-plane+free+imperfect", "+ tubes free, chain 10 um out of the plane", RIG3D,
            LEVEL + FREE + IMPERFECT + NO_FIT + HERTZ, "on"),
    Variant("in-plane+fit", "+ interference 10 um", RIG3D,
            LEVEL + IN_PLANE + PERFECT + FIT + HERTZ, "on"),
    Variant("in-plane+thornton", "+ yielding steel", RIG3D,
            LEVEL + IN_PLANE + PERFECT + NO_FIT + THORNTON, "on"),
    Variant("rig3d", "full 3-D model (rig3d.yaml)", RIG3D, LEVEL, "full"),
    Variant("rig3d-imperfect", "- imperfection", RIG3D, LEVEL + PERFECT, "off"),
    Variant("rig3d-free", "- out of the plane (tubes held, no imperfection)", RIG3D,
            LEVEL + IN_PLANE + PERFECT, "off"),
    Variant("rig3d-fit", "- interference", RIG3D, LEVEL + NO_FIT, "off"),
    Variant("rig3d-thornton", "- yielding steel", RIG3D, LEVEL + HERTZ, "off"),
]
VARIANT = {v.name: v for v in VARIANTS}

# the tied holder (section f.6): one tie per side at mid-height. Its stiffness is not measured
# (no drawing of the holder): 1e3 N/m, about the tube's own out-of-plane stiffness there (780
# N/m), is the smallest of f.2's table that holds the heavy striker's chain; the variant
# "ties 100 times stiffer" says how much the assumption moves
TIE_COUNT, TIE_STIFFNESS = 1, "1e3 N/m"
TIES = [f"guides.ties.count={TIE_COUNT}", f"guides.ties.stiffness={TIE_STIFFNESS}"]
STIFF_TIES = [f"guides.ties.count={TIE_COUNT}", "guides.ties.stiffness=1e5 N/m"]
TIED_VARIANTS = [
    VARIANT["rig-dem-fe"],
    VARIANT["in-plane"],
    Variant("in-plane+free+ties", "+ tubes free, tied", RIG3D,
            LEVEL + FREE + PERFECT + NO_FIT + HERTZ + TIES, "on"),
    Variant("rig3d-tied", "full 3-D model, tied (rig3d.yaml + ties)", RIG3D, LEVEL + TIES,
            "full"),
    Variant("rig3d-tied-stiff", "ties 100 times stiffer (1e5 N/m)", RIG3D, LEVEL + STIFF_TIES,
            "off"),
    Variant("rig3d-untied", "- ties (rig3d.yaml)", RIG3D, LEVEL, "off"),
    Variant("rig3d-tied-imperfect", "- imperfection", RIG3D, LEVEL + PERFECT + TIES, "off"),
    Variant("rig3d-tied-free", "- out of the plane (tubes held, no imperfection, no ties)",
            RIG3D, LEVEL + IN_PLANE + PERFECT, "off"),
    Variant("rig3d-tied-fit", "- interference", RIG3D, LEVEL + NO_FIT + TIES, "off"),
    Variant("rig3d-tied-loose", "interference -> 10 um loose", RIG3D,
            LEVEL + ["guides.clearance=10 um"] + TIES, "off"),
    Variant("rig3d-tied-thornton", "- yielding steel", RIG3D, LEVEL + HERTZ + TIES, "off"),
]
TITLE = (f"Δ = {study.CURVED_MM} mm. Dark: the rig's model (2-D, and in the plane on dem3d-fe) "
         "and the full 3-D model; blue: switched on alone\nin the rig's model in the plane; "
         "red: switched off alone from the full 3-D model")

# --- the calibration: at most three keys, each within a cited range (docs/validation.md f) ---
# stage 1: the straight chain's four measurements fit the steel contacts' damping, e = 0.997
# ... 0.90 (docs/model.md section 2.5); on dem3d-fe the bead-tube contacts act on the straight
# chain too (the interference), so the fit names the steel_steel role
STRAIGHT_FIT = "contact.alpha_n.steel_steel=0.005:0.077"
# stage 2: all twelve fit the top slider's force (no documented value: 1-100 N, the 2-D
# study's bounds) and the holder's fit: an interference of up to 50 um, the tubes' radial
# tolerance (+-25 um) and the plates' holes' positions of the same order
# (configs/rig3d.yaml); a loose fit (a positive clearance) is left out: the curved chain's
# static settle in the held 3-D holder finds no equilibrium there (at +34 um: residual
# 2e-3 bead weights after 560 Newton iterations, docs/validation.md section f)
GUIDE_FITS = ["guides.top_slide_force=1 N:100 N", "guides.clearance=-50 um:0 um"]
# the tied holder's fit reaches a loose one: the tubes' radial tolerance either way (a loose
# holder settles since docs/model.md section 15.9's continuation)
TIED_GUIDE_FITS = ["guides.top_slide_force=1 N:100 N", "guides.clearance=-50 um:50 um"]
REPLICAS = 8


def step_attribution(workers: int, holder: Holder) -> None:
    study.step_attribution(workers, holder.variants, holder.stores, holder.out, holder.refs,
                           holder.title, f"{holder.full_model} for a mechanism off, the rig's "
                           "model in the plane on dem3d-fe for one on")


def step_spread(config: Path, workers: int, holder: Holder) -> None:
    """The run-to-run spread over REPLICAS replicas at the data's curved scenes (light and
    heavy striker): each quantity's mean and sd, spread.json in the holder's tables."""
    store = holder.stores / "spread.h5"
    masses = ", ".join(f"{m:g} g" for m in study.STRIKERS_G)
    if study.RUN["sweep"]:
        study.sweep(config, store, [f"offsets=[{study.CURVED_MM} mm]",
                                           f"striker.masses=[{masses}]",
                                           f"analysis.replicas={REPLICAS}"], workers)
    table = study.summary_of(store)
    out: dict = {"config": str(config.relative_to(ROOT)), "replicas": REPLICAS}
    for mass in study.STRIKERS_G:
        rows = table[np.isclose(table["striker_mass_kg"], mass * 1e-3)]
        out[f"{mass:g}"] = {q: {"mean": float(rows[q].mean()),
                                "sd": float(rows[q].std(ddof=1)), "n": int(len(rows))}
                            for q in ("max_deflection_m", "peak_force_N", "impulse_Ns",
                                      "out_of_plane_growth") if q in rows}
    path = holder.out / "spread.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print("wrote", path.relative_to(ROOT))


def read_spread(holder: Holder) -> dict[float, float] | None:
    """The maximum deflection's relative sd by striker from spread.json (None: not run)."""
    path = holder.out / "spread.json"
    if not path.exists():
        return None
    spread = json.loads(path.read_text())
    return {m: spread[f"{m:g}"]["max_deflection_m"]["sd"]
            / spread[f"{m:g}"]["max_deflection_m"]["mean"] for m in study.STRIKERS_G}


def held_text() -> str:
    """configs/rig3d.yaml with its tubes held in their planes and no imperfection (the model
    the calibration can fit: in free tubes the heavy striker's chain leaves the holder,
    docs/validation.md section f), on dem3d-fe whatever the fitted clearance."""
    text = RIG3D.read_text()
    for old, new in (("  out_of_plane: free\n", "  out_of_plane: fixed  # held (section f)\n"),
                     ("    amplitude: 10 um\n", "    amplitude: 0 um  # none (section f)\n")):
        if old not in text:
            raise SystemExit(f"{RIG3D.name}: expected the line {old.strip()!r}")
        text = text.replace(old, new)
    return text + "solver:\n  model: dem3d-fe\n"


def tied_text() -> str:
    """configs/rig3d.yaml with TIES between each side's tubes (free tubes, the imperfection
    kept): the model the tied study fits (section f.6)."""
    text = RIG3D.read_text()
    old = "  clearance: -10 um\n"
    if old not in text:
        raise SystemExit(f"{RIG3D.name}: expected the line {old.strip()!r}")
    ties = (f"  # one tie per side at mid-height, {TIE_STIFFNESS}: assumed, not measured "
            "(docs/validation.md f.6)\n"
            f"  ties: {{count: {TIE_COUNT}, stiffness: {TIE_STIFFNESS}}}\n")
    return text.replace(old, old + ties) + "solver:\n  model: dem3d-fe\n"


@dataclass(frozen=True)
class Holder:
    """One model of the holder the study runs: its attribution's variants and references,
    the config text the calibration fits and its fitted keys, where its stores, tables and
    calibrated config go."""

    name: str
    variants: list[Variant]
    refs: tuple[str, str]
    fit_text: Callable[[], str]
    guide_fits: list[str]
    stores: Path
    out: Path
    calibrated: Path
    fit_note: str  # the calibrated config's header: what stage 2 started from
    # assumptions no key of the fit covers, each a label and its --set: the prediction
    # matrix again with it changed, the fitted keys as fitted (step_assumptions)
    assumptions: tuple[tuple[str, tuple[str, ...]], ...] = ()

    @property
    def full_model(self) -> str:
        return "the full 3-D model" if self.name == "untied" else "the full tied 3-D model"

    @property
    def title(self) -> str:
        """The attribution figure's title."""
        return TITLE.replace("the full 3-D model", self.full_model)

    @property
    def calibrations(self) -> dict[Path, dict[str, str]]:
        return {self.stores / "calibration-straight": {}, self.stores / "calibration": {}}


HOLDERS = {
    "untied": Holder("untied", VARIANTS, ("rig3d", "in-plane"), held_text, GUIDE_FITS, STORES,
                     OUT, CALIBRATED3D,
                     "rig3d.yaml with its tubes held in their\n#   planes, no imperfection (in "
                     "free tubes the heavy striker's data scene leaves the holder,\n#   section "
                     "f)"),
    "tied": Holder("tied", TIED_VARIANTS, ("rig3d-tied", "in-plane"), tied_text,
                   TIED_GUIDE_FITS, STORES / "tied", OUT / "tied",
                   ROOT / "configs/calibrated3d_tied.yaml",
                   f"rig3d.yaml with one tie of {TIE_STIFFNESS} per\n#   side, its tubes free "
                   "(section f.6)",
                   (("ties 100 times stiffer (1e5 N/m)", tuple(STIFF_TIES)),
                    # the cost is flat on the loose side (step_slice): a loose holder fits
                    # the data within a cost of 1 of the fitted interference
                    ("a loose holder, +15 um (the cost's flat side)",
                     ("guides.clearance=15 um",)))),
}


SLICE_UM = (-40, -25, -15, -10, -5, 0, 5, 15, 30, 50)


def step_slice(workers: int, holder: Holder) -> None:
    """The fit's cost along the clearance (SLICE_UM, within stage 2's bounds), the other keys
    as fitted: whether the data have a second minimum the local fit did not reach, a loose
    one in particular. One store per value at the data's scenes; the cost is the
    calibration's, 1/2 sum z^2 over the twelve measurements: clearance_slice.md."""
    lines = ["| guides.clearance (µm) | cost ½ Σ z² | largest \\|z\\| but the heavy peaks |",
             "|---|---|---|"]
    for um in SLICE_UM:
        store = holder.stores / f"slice-clearance-{um:+d}um.h5"
        if study.RUN["sweep"]:
            study.sweep(holder.calibrated, store, study.DATA_SCENES
                        + [f"guides.clearance={um} um"], workers)
        rows = compare_with_data(study._rel(store), study._rel(study.DATA),
                                 study._rel(holder.stores / f"slice-clearance-{um:+d}um")).rows
        z = [(r.measurement.name, r.measurement.keys["striker.masses"],
              r.difference / r.uncertainty) for r in rows if r.status == "ok"]
        if len(z) != len(rows):
            lines.append(f"| {um:+d} | – ({len(rows) - len(z)} of {len(rows)} not compared) | – |")
            continue
        others = [abs(v) for q, m, v in z if not (q == "peak_force" and m > 0.1)]
        lines.append(f"| {um:+d} | {0.5 * sum(v * v for _, _, v in z):.1f} | "
                     f"{max(others):.2f} |")
    path = holder.out / "clearance_slice.md"
    path.write_text("\n".join(lines) + "\n")
    print("wrote", path.relative_to(ROOT))


def step_assumptions(workers: int, holder: Holder) -> None:
    """The prediction's offsets again with each of ``holder.assumptions`` changed (the fitted
    keys as fitted): how far a choice the data do not fix moves each prediction, beside
    (not inside) the fit's uncertainty: prediction_<config>_assumptions.md."""
    if not holder.assumptions:
        return
    name = holder.calibrated.stem
    base = study.prediction_table(holder.stores / f"{name}-matrix.h5")
    offsets = ", ".join(f"{o:g} mm" for o in (0.0, *study.PREDICT_MM))
    lines = []
    for i, (label, sets) in enumerate(holder.assumptions):
        store = holder.stores / f"{name}-assumption-{i}.h5"
        if study.RUN["sweep"]:
            study.sweep(holder.calibrated, store, [f"offsets=[{offsets}]", *sets], workers)
        changed = study.prediction_table(store)
        lines += [f"**{label}** ({', '.join(sets)}; change from the prediction):", "",
                  "| M (g) | " + " | ".join(f"Δ = {o:g} mm: energy ratio | max deflection"
                                          for o in study.PREDICT_MM)
                  + " | straight: peak force | ∫F dt |",
                  "|---|" + "---|---|" * len(study.PREDICT_MM) + "---|---|"]
        for mass in sorted({k[1] for k in changed}):
            cells = []
            for o in study.PREDICT_MM:
                a, b = base[(o, mass)], changed.get((o, mass))
                cells += ["failed", "–"] if b is None else [
                    f"{b['energy_ratio'] - a['energy_ratio']:+.3f}",
                    f"{(b['max_deflection_m'] / a['max_deflection_m'] - 1) * 100:+.0f} %"]
            a, b = base[(0.0, mass)], changed.get((0.0, mass))
            cells += ["failed", "–"] if b is None else [
                f"{(b['peak_force_N'] / a['peak_force_N'] - 1) * 100:+.1f} %",
                f"{(b['impulse_Ns'] / a['impulse_Ns'] - 1) * 100:+.1f} %"]
            lines.append(f"| {mass:g} | " + " | ".join(cells) + " |")
        lines.append("")
    path = holder.out / f"prediction_{name}_assumptions.md"
    path.write_text("\n".join(lines))
    print("wrote", path.relative_to(ROOT))


def step_escape(workers: int) -> None:
    """configs/rig3d.yaml (free tubes) over the paper's matrix at the curved offsets: which
    strikers' chains stay in the holder (holder_crossing_max_m) and which leave it (the run
    fails, naming when): docs/validation/3d/escape.md."""
    store = STORES / "rig3d-matrix.h5"
    if study.RUN["sweep"]:
        offsets = ", ".join(f"{o:g} mm" for o in (*study.PREDICT_MM, study.CURVED_MM))
        study.sweep(RIG3D, store, [f"offsets=[{offsets}]"], workers)
    st = open_store(store)
    table = st.summary
    rows = {}
    for _, r in table.iterrows():
        key = (round(r["offset_m"] * 1e3, 1), round(r["striker_mass_kg"] * 1e3, 1))
        if r["status"] == "ok":
            m = float(st.run(r["run_id"]).attrs.get("meta_holder_crossing_max_m", math.nan))
            rows[key] = f"in ({m * 1e3:.1f} mm)"
        else:
            error = str(st.run(r["run_id"]).attrs.get("error", ""))
            t = error.split(" at t = ")[1].split(" ms")[0] if " at t = " in error else "?"
            rows[key] = f"**out** at {t} ms" if "left the holder" in error else "failed"
    offsets = sorted({k[0] for k in rows})
    lines = ["| M (g) | " + " | ".join(f"Δ = {o:g} mm" for o in offsets) + " |",
             "|---|" + "---|" * len(offsets)]
    for mass in sorted({k[1] for k in rows}):
        lines.append(f"| {mass:g} | " + " | ".join(rows.get((o, mass), "–") for o in offsets)
                     + " |")
    # the heavy striker's free-tube run up to 20 ms, before its chain leaves the holder: what
    # the spreading does to the force window and the first deflection
    window = STORES / "window-free.h5"
    if study.RUN["sweep"]:
        study.sweep(RIG3D, window, study.DATA_SCENES[:1] + [
            "striker.masses=[678 g]", *VARIANT["in-plane+free"].sets, "solver.t_end=20 ms"],
            workers)
    w = study.summary_of(window)
    curved = w[w["offset_m"] > 0].iloc[0]
    crossing = float(open_store(window).run(curved["run_id"]).attrs["meta_holder_crossing_max_m"])
    lines += ["", "678 g at 40.5 mm in free tubes up to t = 20 ms (before the chain leaves): "
              f"peak {curved['peak_force_N']:.0f} N, ∫F dt {curved['impulse_Ns'] * 1e3:.1f} mN s, "
              f"energy ratio {curved['energy_ratio']:.3f}, max deflection "
              f"{curved['max_deflection_m'] * 1e3:.3g} mm, closest approach "
              f"{crossing * 1e3:.2f} mm."]
    (OUT / "escape.md").write_text("\n".join(lines) + "\n")
    print("wrote", (OUT / "escape.md").relative_to(ROOT))


def step_calibrate(workers: int, holder: Holder) -> None:
    stores = holder.stores
    straight = stores / "yang2012_straight.csv"
    lines = study.DATA.read_text().splitlines()
    straight.write_text("\n".join([lines[0]] + [x for x in lines[1:]
                                                if x.split(",")[1] == "0"]) + "\n")
    straight.with_suffix(".yaml").write_text(study.SIDECAR.read_text())
    base = stores / f"rig3d-{holder.name}.yaml"
    base.write_text(holder.fit_text().replace("name: rig3d\n", f"name: rig3d-{holder.name}\n"))
    stage1 = study.calibrate(base, straight, [STRAIGHT_FIT], stores / "calibration-straight",
                             [], workers, study.STRAIGHT_STEP)
    alpha = study.fitted(stage1)["contact.alpha_n.steel_steel"]
    text = holder.fit_text()
    old = "alpha_n: {steel_steel: 0.01, steel_guide: 0.217}\n"
    if old not in text:
        raise SystemExit(f"{RIG3D.name}: expected the line {old.strip()!r} for stage 1's value")
    text = text.replace(old, f"alpha_n: {{steel_steel: {alpha:.4g}, steel_guide: 0.217}}  # "
                        "steel_steel fitted to the straight chain (docs/validation.md f)\n")
    stage_config = stores / "rig3d-straight-fit.yaml"
    stage_config.write_text(text.replace("name: rig3d\n", "name: rig3d-straight-fit\n"))
    study.calibrate(stage_config, study.DATA, holder.guide_fits, stores / "calibration", [],
                    workers, study.GUIDE_STEP)
    body = (stores / "calibration" / "calibrated.yaml").read_text()
    name = holder.calibrated.stem
    header = (f"# configs/{holder.calibrated.name}: written by benchmarks/validation_study3d.py "
              f"--steps calibrate --holder {holder.name} from\n# configs/rig3d.yaml in two "
              "granchain calibrate stages (docs/validation.md, \"f. The study in three "
              "dimensions\"):\n"
              f"#   stage 1 (the straight chain's data): contact.alpha_n.steel_steel = "
              f"{alpha:.4g} ± {study.stage1_se(stage1):.2g}\n#   stage 2 (below, from "
              f"{stage_config.relative_to(ROOT)} = {holder.fit_note}, and stage 1's "
              "value):\n")
    holder.calibrated.write_text(header + body.replace("name: rig3d-straight-fit-calibrated",
                                                       f"name: {name}"))
    print("wrote", holder.calibrated.relative_to(ROOT))


MODELS = {
    "untied": {"rig-dem-fe": ("full 2-D model (dem-fe)", STORES / "rig-dem-fe.h5"),
               "rig3d": ("full 3-D model (rig3d.yaml)", STORES / "rig3d.h5"),
               "calibrated3d": ("calibrated 3-D", STORES / "calibrated3d-matrix.h5"),
               "calibrated": ("calibrated 2-D (dem-fe)",
                              study.STORES / "calibrated-matrix.h5")},
    "tied": {"rig-dem-fe": ("full 2-D model (dem-fe)", STORES / "tied" / "rig-dem-fe.h5"),
             "rig3d-tied": ("full 3-D model, tied", STORES / "tied" / "rig3d-tied.h5"),
             "calibrated3d_tied": ("calibrated 3-D, tied",
                                   STORES / "tied" / "calibrated3d_tied-matrix.h5"),
             "calibrated3d": ("calibrated 3-D, held", STORES / "calibrated3d-matrix.h5"),
             "calibrated": ("calibrated 2-D (dem-fe)", study.STORES / "calibrated-matrix.h5")},
}


def step_compare(holder: Holder) -> None:
    results = {}
    for name, (label, store) in MODELS[holder.name].items():
        if store.exists():
            out = holder.out / f"compare_{name}"
            c = compare_with_data(study._rel(store), study._rel(study.DATA), study._rel(out))
            print("\n".join(c.lines))
            for png in out.glob("*.png"):
                png.unlink()  # the table only: one figure of them all below
            results[label] = c.rows
    if results:
        study.comparison_figure(results, holder.out / "model_vs_data.png")


def growth_table(holder: Holder) -> str:
    """The imperfection's growth (out_of_plane_growth) and the largest out-of-plane bead
    displacement of every variant with an imperfection, light and heavy striker."""
    lines = ["| model | M (g) | Δ (mm) | max bead |z| (µm) | growth |", "|---|---|---|---|---|"]
    for v in holder.variants:
        store = holder.stores / f"{v.name}.h5"
        if not store.exists():
            continue
        table = study.summary_of(store)
        if "out_of_plane_growth" not in table or table["out_of_plane_growth"].isna().all():
            continue
        for _, r in table.sort_values(["offset_m", "striker_mass_kg"]).iterrows():
            if not math.isfinite(r["out_of_plane_growth"]):
                continue
            lines.append(f"| {v.label} | {r['striker_mass_kg'] * 1e3:g} | "
                         f"{r['offset_m'] * 1e3:g} | {r['max_out_of_plane_m'] * 1e6:.3g} | "
                         f"{r['out_of_plane_growth']:.3g} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", default="attribution,escape,calibrate,spread,compare,prediction")
    ap.add_argument("--holder", choices=sorted(HOLDERS), default="untied",
                    help="the untied holder (sections f.1-f.4) or the tied one (f.6)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rel-step", type=float, default=5e-2)
    ap.add_argument("--tables-only", action="store_true",
                    help="write the tables and figures from the stores as they are")
    args = ap.parse_args()
    holder = HOLDERS[args.holder]
    study.RUN["sweep"] = not args.tables_only
    os.chdir(ROOT)
    holder.stores.mkdir(parents=True, exist_ok=True)
    holder.out.mkdir(parents=True, exist_ok=True)
    for step in args.steps.split(","):
        if step == "attribution":
            step_attribution(args.workers, holder)
            (holder.out / "growth.md").write_text(growth_table(holder))
            print("wrote", (holder.out / "growth.md").relative_to(ROOT))
        elif step == "attribution-figure":
            study.attribution_figure_from_csv(holder.out, holder.title)
        elif step == "spread":
            step_spread(holder.calibrated if holder.calibrated.exists() else RIG3D,
                        args.workers, holder)
        elif step == "escape":
            if holder.name != "untied":
                raise SystemExit("the escape map is the untied holder's (section f.2); the "
                                 "tied holder's matrix is its prediction step's")
            step_escape(args.workers)
        elif step == "calibrate":
            step_calibrate(args.workers, holder)
        elif step == "slice":
            step_slice(args.workers, holder)
        elif step == "compare":
            step_compare(holder)
        elif step == "prediction":
            study.step_prediction(holder.calibrated, True, args.workers, args.rel_step,
                                  holder.stores, holder.out, holder.calibrations,
                                  read_spread(holder), straight=True)
            step_assumptions(args.workers, holder)
        else:
            raise SystemExit(f"unknown step {step!r}")


if __name__ == "__main__":
    main()
