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
* ``prediction``: configs/calibrated3d.yaml over the paper's full matrix: the energy ratio and
  maximum deflection at Delta = 11.4 and 24.1 mm and the straight chain's peak force and
  impulse at every striker, with the fit's covariance propagated:
  docs/validation/3d/prediction_calibrated3d.*.

    .venv/bin/python benchmarks/validation_study3d.py [--steps attribution,escape,calibrate,
        spread,compare,prediction] [--workers 2] [--tables-only]
"""

from __future__ import annotations

import argparse
import json
import math
import os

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
CALIBRATIONS = {STORES / "calibration-straight": {}, STORES / "calibration": {}}
REPLICAS = 8


def step_attribution(workers: int) -> None:
    study.step_attribution(workers, VARIANTS, STORES, OUT, ("rig3d", "in-plane"), TITLE,
                           "the full 3-D model for a mechanism off, the rig's model in the "
                           "plane on dem3d-fe for one on")


def step_spread(config: str, workers: int) -> None:
    """The run-to-run spread over REPLICAS replicas at the data's curved scenes (light and
    heavy striker): each quantity's mean and sd, docs/validation/3d/spread.json."""
    store = STORES / "spread.h5"
    masses = ", ".join(f"{m:g} g" for m in study.STRIKERS_G)
    if study.RUN["sweep"]:
        study.sweep(ROOT / config, store, [f"offsets=[{study.CURVED_MM} mm]",
                                           f"striker.masses=[{masses}]",
                                           f"analysis.replicas={REPLICAS}"], workers)
    table = study.summary_of(store)
    out: dict = {"config": config, "replicas": REPLICAS}
    for mass in study.STRIKERS_G:
        rows = table[np.isclose(table["striker_mass_kg"], mass * 1e-3)]
        out[f"{mass:g}"] = {q: {"mean": float(rows[q].mean()),
                                "sd": float(rows[q].std(ddof=1)), "n": int(len(rows))}
                            for q in ("max_deflection_m", "peak_force_N", "impulse_Ns",
                                      "out_of_plane_growth") if q in rows}
    path = OUT / "spread.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print("wrote", path.relative_to(ROOT))


def read_spread() -> dict[float, float] | None:
    """The maximum deflection's relative sd by striker from spread.json (None: not run)."""
    path = OUT / "spread.json"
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


def step_calibrate(workers: int) -> None:
    straight = STORES / "yang2012_straight.csv"
    lines = study.DATA.read_text().splitlines()
    straight.write_text("\n".join([lines[0]] + [x for x in lines[1:]
                                                if x.split(",")[1] == "0"]) + "\n")
    straight.with_suffix(".yaml").write_text(study.SIDECAR.read_text())
    held = STORES / "rig3d-held.yaml"
    held.write_text(held_text().replace("name: rig3d\n", "name: rig3d-held\n"))
    stage1 = study.calibrate(held, straight, [STRAIGHT_FIT], STORES / "calibration-straight",
                             [], workers, study.STRAIGHT_STEP)
    alpha = study.fitted(stage1)["contact.alpha_n.steel_steel"]
    text = held_text()
    old = "alpha_n: {steel_steel: 0.01, steel_guide: 0.217}\n"
    if old not in text:
        raise SystemExit(f"{RIG3D.name}: expected the line {old.strip()!r} for stage 1's value")
    text = text.replace(old, f"alpha_n: {{steel_steel: {alpha:.4g}, steel_guide: 0.217}}  # "
                        "steel_steel fitted to the straight chain (docs/validation.md f)\n")
    stage_config = STORES / "rig3d-straight-fit.yaml"
    stage_config.write_text(text.replace("name: rig3d\n", "name: rig3d-straight-fit\n"))
    study.calibrate(stage_config, study.DATA, GUIDE_FITS, STORES / "calibration", [], workers,
                    study.GUIDE_STEP)
    body = (STORES / "calibration" / "calibrated.yaml").read_text()
    header = ("# configs/calibrated3d.yaml: written by benchmarks/validation_study3d.py --steps "
              "calibrate from\n# configs/rig3d.yaml in two granchain calibrate stages "
              "(docs/validation.md, \"f. The study in three dimensions\"):\n"
              f"#   stage 1 (the straight chain's data): contact.alpha_n.steel_steel = "
              f"{alpha:.4g} ± {study.stage1_se(stage1):.2g}\n#   stage 2 (below, from "
              "results/validation/3d/rig3d-straight-fit.yaml = rig3d.yaml with its tubes "
              "held in their\n#   planes, no imperfection (in free tubes the heavy "
              "striker's data scene leaves the holder,\n#   section f), and stage 1's "
              "value):\n")
    CALIBRATED3D.write_text(header + body.replace("name: rig3d-straight-fit-calibrated",
                                                  "name: calibrated3d"))
    print("wrote", CALIBRATED3D.relative_to(ROOT))


MODELS = {"rig-dem-fe": ("full 2-D model (dem-fe)", STORES / "rig-dem-fe.h5"),
          "rig3d": ("full 3-D model (rig3d.yaml)", STORES / "rig3d.h5"),
          "calibrated3d": ("calibrated 3-D", STORES / "calibrated3d-matrix.h5"),
          "calibrated": ("calibrated 2-D (dem-fe)", study.STORES / "calibrated-matrix.h5")}


def step_compare() -> None:
    results = {}
    for name, (label, store) in MODELS.items():
        if store.exists():
            c = compare_with_data(study._rel(store), study._rel(study.DATA),
                                  study._rel(OUT / f"compare_{name}"))
            print("\n".join(c.lines))
            for png in (OUT / f"compare_{name}").glob("*.png"):
                png.unlink()  # the table only: one figure of them all below
            results[label] = c.rows
    if results:
        study.comparison_figure(results, OUT / "model_vs_data.png")


def growth_table() -> str:
    """The imperfection's growth (out_of_plane_growth) and the largest out-of-plane bead
    displacement of every variant with an imperfection, light and heavy striker."""
    lines = ["| model | M (g) | Δ (mm) | max bead |z| (µm) | growth |", "|---|---|---|---|---|"]
    for v in VARIANTS:
        store = STORES / f"{v.name}.h5"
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
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rel-step", type=float, default=5e-2)
    ap.add_argument("--tables-only", action="store_true",
                    help="write the tables and figures from the stores as they are")
    args = ap.parse_args()
    study.RUN["sweep"] = not args.tables_only
    os.chdir(ROOT)
    STORES.mkdir(parents=True, exist_ok=True)
    OUT.mkdir(parents=True, exist_ok=True)
    for step in args.steps.split(","):
        if step == "attribution":
            step_attribution(args.workers)
            (OUT / "growth.md").write_text(growth_table())
            print("wrote", (OUT / "growth.md").relative_to(ROOT))
        elif step == "spread":
            step_spread("configs/calibrated3d.yaml" if CALIBRATED3D.exists()
                        else "configs/rig3d.yaml", args.workers)
        elif step == "escape":
            step_escape(args.workers)
        elif step == "calibrate":
            step_calibrate(args.workers)
        elif step == "compare":
            step_compare()
        elif step == "prediction":
            study.step_prediction(CALIBRATED3D, True, args.workers, args.rel_step, STORES, OUT,
                                  CALIBRATIONS, read_spread(), straight=True)
        else:
            raise SystemExit(f"unknown step {step!r}")


if __name__ == "__main__":
    main()
