"""Issue 17's study (docs/validation.md, "The study"): the model against the measurements of
Yang, Dunatunga & Daraio (2012), mechanism by mechanism. The measurements are read from the
repository's copy, tests/data/yang2012_measured.csv and its sidecar (``DATA``; byte for byte
the shared data folder's file, which tests/test_validation_data.py checks where that folder
is at hand), never from the shared folder itself.

Steps (each resumable: every scene set is a ``granchain sweep`` into its own store under
results/validation/, which runs only what the store still lacks):

* ``paper``: configs/paper.yaml at the scenes the data needs (offsets 0 and 40.5 mm, the
  14.1 g and 678 g strikers) under the data's conventions (preload subtracted), against
  yang2012_measured.csv: docs/validation/paper_vs_data.csv.
* ``attribution``: at Delta = 40.5 mm (and the straight partners, for the energy ratio), the
  full model (configs/rig.yaml), each mechanism switched off alone from it, and each of the
  paper-missing mechanisms switched on alone from the paper's model: peak force, energy
  ratio, impulse, maximum deflection and the energy account's split of where the impact
  energy went: docs/validation/attribution.csv, attribution.png, energy_split.csv.
* ``attribution-figure``: attribution.png redrawn from the committed attribution.csv (no
  store needed; also in benchmarks/validation_study3d.py).
* ``prediction``: a config (configs/calibrated.yaml, else configs/rig.yaml) over the paper's
  full matrix, and the energy ratio and maximum deflection at Delta = 11.4 and 24.1 mm, with
  the fit's covariance (from the calibration's report, when there is one) propagated by
  finite differences: docs/validation/prediction.csv, prediction.png.

    .venv/bin/python benchmarks/validation_study.py [--steps paper,attribution,prediction]
        [--workers 2] [--config configs/calibrated.yaml] [--no-fit] [--tables-only]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from granchain.energy import split_of  # noqa: E402
from granchain.report.figures import DPI, STYLE, WIDTH  # noqa: E402
from granchain.store import open_store  # noqa: E402
from granchain.validation.compare import compare_with_data  # noqa: E402
from granchain.validation.data import load_data  # noqa: E402

# the paper's measurements: the repository's byte-for-byte copy of the shared data folder's
# file (read here, so the study runs from a clone alone)
DATA = ROOT / "tests/data/yang2012_measured.csv"
SIDECAR = DATA.with_suffix(".yaml")
STORES = ROOT / "results/validation"
OUT = ROOT / "docs/validation"
PAPER = ROOT / "configs/paper.yaml"
RIG = ROOT / "configs/rig.yaml"
CALIBRATED = ROOT / "configs/calibrated.yaml"

CURVED_MM = 40.5
STRIKERS_G = (14.1, 678.0)
DATA_SCENES = [f"offsets=[0 mm, {CURVED_MM} mm]",
               f"striker.masses=[{', '.join(f'{m:g} g' for m in STRIKERS_G)}]"]
# the data's convention (yang2012_measured.yaml): a piezoelectric sensor, preload drained
DATA_CONVENTION = ["analysis.preload=subtract"]

# one run's maximum deflection is a sample of a distribution (docs/accuracy.md): its sd over
# replicas at Delta = 40.5 mm, relative, light and heavy striker
DEFLECTION_SPREAD = {14.1: 0.0029, 678.0: 0.0100}

# --- the mechanisms (docs/model.md sections 2.5, 2.6, 6.5, 14-16) --------------------------
TAN45 = math.cos(math.radians(45.0))
LAMBDA = 0.656  # the paper's sphere-cylinder factor (docs/model.md section 3)
TUBES = ["guides.tubes_per_side=2", "guides.tube_angle=45 deg"]
VISCO = ["guides.material=ptfe_viscoelastic"]
SLIDER = ["guides.top_slide_force=5 N"]
ROLES = ["contact.alpha_n.steel_guide=0.217"]
SENSOR = ["sensor.stiffness=1 kN/um", "sensor.cap_mass=5.2 g", "analysis.signal=transducer",
          "analysis.sensor_bandwidth=36 kHz"]
# no documented value: a steel plate of 200 g and 7.7 cm (J = m L^2 / 12), a soft linkage
# (its lateral mode near 35 Hz); the values of issue 15's mechanism scenes (tests/scenes.py)
PLATE = ["guides.top_fixed=[]", "guides.top_plate.mass=200 g",
         "guides.top_plate.inertia=1e-4", "guides.top_plate.lateral_stiffness=1e4",
         "guides.top_plate.rotational_stiffness=10"]
# rigid guides with the two-tube holder's contact law (docs/model.md section 15): the config
# refuses tubes with rigid guides, so the holder's factors go into the keys that scale the
# one-tube law: B_h = 2 cos^(5/2) 45deg B through lambda (B ~ sqrt(lambda)), which also
# gives gamma_n's factor 2 cos^(9/4) 45deg exactly; the tangential dashpot's 2 cos^(1/4)
# through alpha_t; the wedge's mu / cos 45deg; the Mindlin spring gets 0.84 k_t instead of
# 1.68 k_t (no key scales it alone)
HOLDER_B = 2.0 * TAN45 ** 2.5
RIGID_WITH_HOLDER_LAW = [
    "guides.rigid=true", "guides.tubes_per_side=1", "guides.tube_angle=0",
    "guides.top_slide_force=null", f"contact.sphere_cylinder_lambda={LAMBDA * HOLDER_B**2:.6g}",
    f"contact.friction.steel_guide={0.04 / TAN45:.6g}",
    f"contact.alpha_t_ratio.steel_guide={10.0 * 2 * TAN45**0.25 / math.sqrt(HOLDER_B):.6g}"]
# bead-guide compliance off: B (and k_t) x100 through lambda x10^4
STIFF_CONTACT = [f"contact.sphere_cylinder_lambda={LAMBDA * 1e4:g}"]
V0 = math.sqrt(2 * 9.81 * 1e-2)  # the impact speed auto gives with gravity on


@dataclass(frozen=True)
class Variant:
    name: str
    label: str
    config: Path
    sets: list[str] = field(default_factory=list)
    group: str = ""  # "full", "off" (from the full model), "on" (from the paper's model)


VARIANTS = [
    Variant("paper", "paper's model", PAPER, DATA_CONVENTION, "paper"),
    Variant("paper+tubes", "+ four tubes", PAPER, DATA_CONVENTION + TUBES, "on"),
    Variant("paper+visco", "+ viscoelastic guides", PAPER, DATA_CONVENTION + VISCO, "on"),
    Variant("paper+plate", "+ top plate", PAPER, DATA_CONVENTION + PLATE, "on"),
    Variant("paper+slider", "+ top slider", PAPER, DATA_CONVENTION + SLIDER, "on"),
    Variant("paper+plate+slider", "+ top plate and slider", PAPER,
            DATA_CONVENTION + PLATE + SLIDER, "on"),
    Variant("paper+roles", "+ damping per role", PAPER, DATA_CONVENTION + ROLES, "on"),
    Variant("paper+sensor", "+ sensor", PAPER, DATA_CONVENTION + SENSOR, "on"),
    Variant("rig", "full model", RIG, [], "full"),
    Variant("rig-flex", "- guide flexibility", RIG, RIGID_WITH_HOLDER_LAW, "off"),
    Variant("rig-compliance", "- bead-guide compliance", RIG, STIFF_CONTACT, "off"),
    Variant("rig-friction", "- friction", RIG,
            ["contact.friction.steel_steel=0", "contact.friction.steel_guide=0"], "off"),
    Variant("rig-damping", "- contact damping", RIG, ["contact.alpha_n=0"], "off"),
    Variant("rig-gravity", "- gravity", RIG,
            ["gravity=0", f"striker.impact_velocity={V0:.9g}"], "off"),
    Variant("rig-settle", "- settle", RIG, ["solver.settle=false"], "off"),
    Variant("rig-tubes", "- four tubes", RIG,
            ["guides.tubes_per_side=1", "guides.tube_angle=0"], "off"),
    Variant("rig-visco", "- viscoelastic guides", RIG, ["guides.material=ptfe"], "off"),
    Variant("rig-slider", "- top slider", RIG, ["guides.top_slide_force=null"], "off"),
    Variant("rig-roles", "- damping per role", RIG, ["contact.alpha_n=0.01"], "off"),
    Variant("rig-sensor", "- sensor", RIG,
            ["sensor.stiffness=null", "sensor.cap_mass=null", "analysis.signal=contact",
             "analysis.sensor_bandwidth=null"], "off"),
    Variant("rig-plate", "full model, plate instead of viscoelastic", RIG,
            ["guides.material=ptfe", *PLATE], "full"),
]
VARIANT = {v.name: v for v in VARIANTS}


def sweep(config: Path, store: Path, sets: list[str], workers: int) -> None:
    """``granchain sweep`` of ``config`` with ``sets`` into ``store`` (resumes)."""
    cmd = ["nice", "-n", "10", str(ROOT / ".venv/bin/granchain"), "sweep", str(config),
           "-o", str(store), "--workers", str(workers)]
    for s in sets:
        cmd += ["--set", s]
    print("$", " ".join(cmd[3:]), flush=True)
    done = subprocess.run(cmd, cwd=ROOT)
    if done.returncode not in (0, 1):
        raise SystemExit(f"{store}: the sweep ended with status {done.returncode}")


RUN = {"sweep": True}  # --tables-only: read the stores as they are


def run_variant(v: Variant, workers: int, stores: Path = STORES) -> Path:
    store = stores / f"{v.name}.h5"
    if RUN["sweep"] or not store.exists():
        sweep(v.config, store, DATA_SCENES + v.sets, workers)
    return store


# --- the data -------------------------------------------------------------------------------
def read_data() -> list[dict]:
    """The measurements (granchain.validation.data: the row's std, else the sidecar's
    default), in the data's units."""
    rows = []
    for m in load_data(DATA).measurements:
        keys = m.keys
        rows.append({"quantity": m.name, "offset_mm": round(keys["offsets"] * 1e3, 3),
                     "striker_mass_g": round(keys["striker.masses"] * 1e3, 3),
                     "value": m.value / m.scale, "std": m.std / m.scale, "unit": m.unit})
    return rows


def summary_of(store: Path):
    table = open_store(store).summary
    return table[table["status"] == "ok"]


def compare(name: str) -> list[str]:
    """``granchain compare STORE DATA.csv`` of results/validation/NAME.h5 into
    docs/validation/compare_NAME/ (table and figures); its printed lines."""
    out = OUT / f"compare_{name}"
    lines = compare_with_data(_rel(STORES / f"{name}.h5"), _rel(DATA), _rel(out)).lines
    print("\n".join(lines))
    return lines


def write_csv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    print("wrote", path.relative_to(ROOT))


# --- the energy account ----------------------------------------------------------------------
CHAIN_CONTACTS = ("striker_bead", "bead_bead", "bead_sensor")


def energy_split(store: Path, run_id: str) -> dict[str, float]:
    """Where the impact energy went over the run, as fractions of 1/2 M v0^2: the contacts'
    dissipation (chain contacts; bead-guide normal dashpots; bead-guide tangential dashpots
    and sliding), the guides' Maxwell arms, the top slider, Rayleigh damping, what is stored
    at t_end (kinetic, contact and guide strain energy) and the work gravity did after the
    impact (the heavy striker keeps sinking: it adds to what can be dissipated), and the
    balance's error. dissipated + stored = 1 + gravity_work + error."""
    run = open_store(store).run(run_id)
    impact = float(run.attrs["meta_impact_energy_J"])
    split = split_of(run.attrs)
    chain = sum(split.get(ch, {}).get(c, 0.0) for ch in split for c in CHAIN_CONTACTS)
    guide_normal = split.get("normal", {}).get("bead_guide", 0.0)
    guide_tangential = sum(split.get(ch, {}).get("bead_guide", 0.0)
                           for ch in ("tangential", "sliding"))

    def last(name: str) -> float:
        a = run.arrays.get(name)
        return float(a[-1]) if a is not None and a.size else 0.0

    stored = sum(last(n) - float(run.arrays[n][0]) if n in run.arrays else 0.0
                 for n in ("energy_kinetic", "energy_contact", "energy_guide_strain"))
    return {"chain_contacts": chain / impact, "bead_guide_normal": guide_normal / impact,
            "bead_guide_tangential_sliding": guide_tangential / impact,
            "viscoelastic": last("energy_dissipated_viscoelastic") / impact,
            "top_slider": last("energy_dissipated_top_slider") / impact,
            "plastic": last("energy_dissipated_plastic") / impact,
            "structural": last("energy_dissipated_structural") / impact,
            "stored_at_t_end": (stored + impact) / impact,
            "gravity_work": -last("energy_gravity") / impact,
            "balance_error": last("energy_error") / impact,
            "t_end_s": float(run.attrs["meta_t_end"])}


# --- steps ----------------------------------------------------------------------------------
def step_paper(workers: int) -> None:
    run_variant(VARIANT["paper"], workers)
    compare("paper")


ATTR_QUANTITIES = {"peak_force_N": "peak force (N)", "impulse_Ns": "∫F dt (N s)",
                   "energy_ratio": "energy ratio", "max_deflection_m": "max deflection (m)"}


def step_attribution(workers: int, variants: list[Variant] | None = None,
                     stores: Path = STORES, out: Path = OUT,
                     refs: tuple[str, str] = ("rig", "paper"), title: str = "",
                     ref_text: str | None = None) -> None:
    """The attribution's tables and figure of ``variants`` (VARIANTS) into ``out``: each
    "off" variant against refs[0], each "on" one against refs[1]."""
    rows, splits = [], []
    for v in VARIANTS if variants is None else variants:
        store = run_variant(v, workers, stores)
        table = summary_of(store)
        for mass in STRIKERS_G:
            curved = table[np.isclose(table["offset_m"], CURVED_MM * 1e-3)
                           & np.isclose(table["striker_mass_kg"], mass * 1e-3)]
            straight = table[np.isclose(table["offset_m"], 0.0)
                             & np.isclose(table["striker_mass_kg"], mass * 1e-3)]
            if curved.empty:
                why = failure_of(store, mass)
                print(f"{v.name}: no ok run at {mass:g} g: {why}", flush=True)
                if why:  # the row says so, its quantities blank
                    rows.append({"variant": v.name, "label": v.label, "note": why,
                                 "group": v.group, "striker_g": mass,
                                 **{q: math.nan for q in ATTR_QUANTITIES},
                                 "straight_peak_force_N": math.nan,
                                 "straight_impulse_Ns": math.nan, "energy_error_rel": math.nan,
                                 "dt_s": math.nan, "n_steps": 0, "wall_time_s": math.nan})
                continue
            c = curved.iloc[0]
            row = {"variant": v.name, "label": v.label, "note": "", "group": v.group,
                   "striker_g": mass,
                   **{q: float(c[q]) for q in ATTR_QUANTITIES},
                   "straight_peak_force_N": float(straight["peak_force_N"].iloc[0])
                   if len(straight) else math.nan,
                   "straight_impulse_Ns": float(straight["impulse_Ns"].iloc[0])
                   if len(straight) else math.nan,
                   "energy_error_rel": float(c["energy_error_rel"]), "dt_s": float(c["dt_s"]),
                   "n_steps": int(c["n_steps"]), "wall_time_s": float(c["wall_time_s"])}
            rows.append(row)
            splits.append({"variant": v.name, "label": v.label, "striker_g": mass,
                           **energy_split(store, c["run_id"])})
    write_csv(out / "attribution.csv", rows)
    write_csv(out / "energy_split.csv", splits)
    (out / "attribution.md").write_text(attribution_markdown(rows, splits, refs, *(
        (ref_text,) if ref_text else ())))
    print("wrote", (out / "attribution.md").relative_to(ROOT))
    attribution_figure(rows, out / "attribution.png", title)


def failure_of(store: Path, mass: float) -> str:
    """Why the curved run of striker ``mass`` (g) in ``store`` failed, shortly ("" if it is
    not there): "left the holder at t = ... ms" or "failed"."""
    st = open_store(store)
    table = st.summary
    rows = table[np.isclose(table["offset_m"], CURVED_MM * 1e-3)
                 & np.isclose(table["striker_mass_kg"], mass * 1e-3)]
    if rows.empty:
        return ""
    error = str(st.run(rows["run_id"].iloc[0]).attrs.get("error", ""))
    if "left the holder" in error:
        return "left the holder at t = " + error.split(" at t = ")[1].split(" ms")[0] + " ms"
    return "failed"


def attribution_markdown(rows: list[dict], splits: list[dict],
                         refs: tuple[str, str] = ("rig", "paper"),
                         ref_text: str = "the full model for a mechanism off, the paper's "
                                         "model for one on") -> str:
    """The attribution's two tables as docs/validation.md shows them: the four quantities
    (with the change from the reference: refs[0], the full model, for "off", refs[1], the
    paper's, for "on"), and the energy split in % of the impact energy (the work of
    yielding where a model yields)."""
    ref = {(r["variant"], r["striker_g"]): r for r in rows}
    out = []
    for mass in STRIKERS_G:
        out += [f"**{mass:g} g, Δ = {CURVED_MM} mm** (change from the reference in brackets: "
                f"{ref_text})", "",
                "| model | peak force (N) | ∫F dt (mN s) | energy ratio | max deflection (mm) |"
                " straight peak (N) |", "|---|---|---|---|---|---|"]
        for r in rows:
            if r["striker_g"] != mass:
                continue
            base = ref.get((refs[0] if r["group"] == "off" else refs[1], mass))
            cells = []
            for q, scale, fmt in (("peak_force_N", 1, ".0f"), ("impulse_Ns", 1e3, ".1f"),
                                  ("energy_ratio", 1, ".3f"), ("max_deflection_m", 1e3, ".3g")):
                v = r[q] * scale
                cell = "–" if math.isnan(v) else f"{v:{fmt}}"
                b = math.nan if base is None else base[q] * scale
                if base is not r and r["group"] in ("on", "off") and not math.isnan(v) \
                        and not math.isnan(b):
                    cell += (f" ({v - b:+.3f})" if q == "energy_ratio"
                             else f" ({(v - b) / b * 100:+.0f} %)")
                cells.append(cell)
            straight_peak = r["straight_peak_force_N"]
            cells.append("–" if math.isnan(straight_peak) else f"{straight_peak:.0f}")
            note = f": {r['note']}" if r.get("note") else ""
            out.append(f"| {r['label']}{note} | " + " | ".join(cells) + " |")
        out.append("")
    yielding = any(sp.get("plastic", 0.0) > 0.0 for sp in splits)
    out += ["Where the impact energy went over the run (% of ½ M v0²; t_end = one guide period, "
            "about 70 ms; rigid guides: 2 ms): dissipated in the chain's contacts (striker, "
            "beads, sensor), in the bead-guide normal dashpots, in the bead-guide tangential "
            "dashpots and sliding, in the guides' Maxwell arms and in the top slider"
            + (", the work of yielding" if yielding else "") + "; stored "
            "at t_end; the work gravity did after the impact.", "",
            "| model | M (g) | chain contacts | bead-guide normal | bead-guide tangential + "
            "sliding | viscoelastic | top slider | " + ("yielding | " if yielding else "")
            + "stored at t_end | gravity work |",
            "|---|---|---|---|---|---|---|---|---|" + ("---|" if yielding else "")]
    for sp in splits:
        cells = [f"{sp[k] * 100:.1f}" for k in (
            "chain_contacts", "bead_guide_normal", "bead_guide_tangential_sliding",
            "viscoelastic", "top_slider", *(("plastic",) if yielding else ()),
            "stored_at_t_end", "gravity_work")]
        out.append(f"| {sp['label']} | {sp['striker_g']:g} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


ATTR_PANELS = {"peak_force_N": ("peak (N)", 1.0), "impulse_Ns": ("∫F dt (mN s)", 1e3),
               "energy_ratio": ("energy ratio", 1.0), "max_deflection_m": ("max δ (mm)", 1e3)}


def attribution_figure_from_csv(out: Path = OUT, title: str = "") -> None:
    """attribution.png redrawn from the committed attribution.csv in ``out`` (no store
    needed): the rows as step_attribution wrote them."""
    text = ("variant", "label", "note", "group")
    with (out / "attribution.csv").open(newline="") as f:
        rows = [{k: v if k in text else float(v or "nan") for k, v in r.items()}
                for r in csv.DictReader(f)]
    attribution_figure(rows, out / "attribution.png", title)


def attribution_figure(rows: list[dict], path: Path = OUT / "attribution.png",
                       title: str = "") -> None:
    """Each model's four quantities per striker: the reference models dark, a mechanism on
    alone in the paper's model (or ``title``'s reference) blue, one off alone from the full
    model red; the measured value and its standard uncertainty as a green line and band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = {(r["quantity"], r["striker_mass_g"]): r for r in read_data()
            if r["offset_mm"] == CURVED_MM}
    keys = {"peak_force_N": "peak_force", "impulse_Ns": "impulse",
            "energy_ratio": "energy_ratio", "max_deflection_m": "max_deflection"}
    colour = {"paper": "0.25", "full": "0.25", "on": "tab:blue", "off": "tab:red"}
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(2, 4, figsize=(WIDTH, 7.0), sharey=True)
        for i, mass in enumerate(STRIKERS_G):
            sel = [r for r in rows if r["striker_g"] == mass]
            y = np.arange(len(sel))
            for j, (q, (panel, scale)) in enumerate(ATTR_PANELS.items()):
                ax = axes[i, j]
                vals = np.array([r[q] for r in sel]) * scale
                ax.barh(y, np.nan_to_num(vals), color=[colour[r["group"]] for r in sel],
                        height=0.7)
                if j == 0:  # a failed run's row says why
                    for k, r in enumerate(sel):
                        if r.get("note"):
                            ax.text(0.02, k, r["note"], transform=ax.get_yaxis_transform(),
                                    va="center", fontsize=5, color="0.3")
                d = data.get((keys[q], mass))
                if d is not None:
                    dscale = scale * (1e-3 if q == "max_deflection_m" else 1.0)
                    v, u = d["value"] * dscale, d["std"] * dscale
                    ax.axvspan(v - u, v + u, color="tab:green", alpha=0.25, lw=0)
                    ax.axvline(v, color="tab:green", lw=1.0,
                               label="measured ± u" if i == j == 0 else None)
                ax.set_title(f"{panel}\n{mass:g} g", fontsize=7)
                ax.set_yticks(y, [r["label"] for r in sel])
        axes[0, 0].invert_yaxis()
        fig.legend(loc="lower center", ncol=1, frameon=False)
        fig.suptitle(title or (f"Δ = {CURVED_MM} mm. Dark: the paper's and the full model; "
                               "blue: switched on alone in the paper's model;\nred: switched "
                               "off alone from the full model"), fontsize=7)
        fig.tight_layout(rect=(0, 0.03, 1, 1))
        fig.savefig(path, dpi=DPI // 2)
        plt.close(fig)
    print("wrote", path.relative_to(ROOT))


def comparison_figure(results: dict[str, list], path: Path) -> None:
    """Model against data: each model's value over the measured one (log scale), the data's
    standard uncertainty as an error bar about 1, one marker per model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    markers = ("o", "s", "^", "D", "v")
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(WIDTH, 3.2))
        first = next(iter(results.values()))
        x = np.arange(len(first))
        ax.errorbar(x, np.ones(len(first)),
                    yerr=[r.measurement.std / r.measurement.value for r in first],
                    fmt="_", color="tab:green", capsize=3, label="measured ± u")
        for k, (name, rows) in enumerate(results.items()):
            ax.plot(x + 0.1 * (k + 1), [r.model / r.measurement.value for r in rows],
                    markers[k % len(markers)], label=name)
        ax.set_yscale("log")
        plain = FuncFormatter(lambda v, _: f"{v:g}")
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(plain)
        ax.set_xticks(x, [f"{r.measurement.name}, {r.measurement.label()}" for r in first],
                      rotation=50, ha="right")
        ax.set_ylabel("model / measured")
        ax.legend(ncol=2)
        fig.tight_layout()
        fig.savefig(path, dpi=DPI // 2)
        plt.close(fig)
    print("wrote", path.relative_to(ROOT))


# model -> its store at (at least) the data's scenes; the calibrated model's is the
# prediction's matrix (the same run ids as the calibration's last evaluation)
MODELS = {"paper": ("paper's model", "paper.h5"), "rig": ("full model (rig.yaml)", "rig.h5"),
          "rig-plate": ("full model, plate variant", "rig-plate.h5"),
          "calibrated": ("calibrated", "calibrated-matrix.h5")}


FIGURES_OF = ("paper", "calibrated")  # whose comparison figures docs/validation/ keeps


def step_compare() -> None:
    """granchain compare of every model store there is, and one figure of them all."""
    results = {}
    for name, (label, store) in MODELS.items():
        if (STORES / store).exists():
            comparison = compare_with_data(_rel(STORES / store), _rel(DATA),
                                           _rel(OUT / f"compare_{name}"))
            print("\n".join(comparison.lines))
            if name not in FIGURES_OF:  # keep the committed folder small: the table only
                for png in (OUT / f"compare_{name}").glob("*.png"):
                    png.unlink()
            results[label] = comparison.rows
    comparison_figure(results, OUT / "model_vs_data.png")


# --- the calibration ------------------------------------------------------------------------
# at most three keys, the ones no measurement fixes, within their physical bounds
# (docs/validation.md, "c. The calibration"): stage 1, the straight chain's four measurements
# (chain1d: only the steel contacts' damping and the sensor act there) fit the steel-steel
# damping; stage 2, with it fixed, all twelve measurements fit the guide keys
STRAIGHT_FIT = "contact.alpha_n=0.005:0.077"  # e = 0.997 ... 0.90 (docs/model.md section 2.5)
GUIDE_FITS = ["guides.top_slide_force=1 N:100 N",
              "materials.ptfe_viscoelastic.loss_factor=0.05:0.15"]
# relative steps: the straight chain's quantities are smooth (the default 1e-2); the
# deflection's response to F_c (d ln δ / d ln F_c about -0.64) must stand above its 1 % spread
STRAIGHT_STEP, GUIDE_STEP = 1e-2, 5e-2


def _rel(path: Path) -> str:
    """``path`` relative to the repository: what the written files name (no machine paths)."""
    return os.path.relpath(path, ROOT)


def calibrate(config: Path, data: Path, fits: list[str], out: Path, sets: list[str],
              workers: int, step: float) -> dict:
    cmd = ["nice", "-n", "10", str(ROOT / ".venv/bin/granchain"), "calibrate", _rel(config),
           _rel(data), "-o", _rel(out), "--workers", str(workers), "--diff-step", f"{step:g}"]
    if step == GUIDE_STEP:  # the 22 evaluations of docs/validation.md's stage 2, and margin
        cmd += ["--max-evaluations", "24"]
    for f in fits:
        cmd += ["--fit", f]
    for x in sets:
        cmd += ["--set", x]
    print("$", " ".join(cmd[3:]), flush=True)
    if subprocess.run(cmd, cwd=ROOT).returncode != 0:
        raise SystemExit(f"{out}: the calibration failed")
    return json.loads((out / "calibration.json").read_text())


def fitted(report: dict) -> dict[str, float]:
    if "fitted" in report:
        return {k: float(v["value"]) for k, v in report["fitted"].items()}
    return {k["key"]: float(k["value"]) for k in report["keys"]}


def step_calibrate(workers: int) -> None:
    straight = STORES / "yang2012_straight.csv"
    lines = DATA.read_text().splitlines()
    straight.write_text("\n".join([lines[0]] + [x for x in lines[1:]
                                                if x.split(",")[1] == "0"]) + "\n")
    straight.with_suffix(".yaml").write_text(SIDECAR.read_text())
    stage1 = calibrate(RIG, straight, [STRAIGHT_FIT], STORES / "calibration-straight",
                       ["contact.alpha_n=0.01"], 1, STRAIGHT_STEP)
    alpha = fitted(stage1)["contact.alpha_n"]
    text = RIG.read_text().replace(
        "alpha_n: {steel_steel: 0.01, steel_guide: 0.217}",
        f"alpha_n: {{steel_steel: {alpha:.4g}, steel_guide: 0.217}}  # steel_steel fitted to "
        "the straight chain (docs/validation.md)").replace("name: rig\n",
                                                           "name: rig-straight-fit\n")
    stage_config = STORES / "rig-straight-fit.yaml"
    stage_config.write_text(text)
    calibrate(stage_config, DATA, GUIDE_FITS, STORES / "calibration", [], workers, GUIDE_STEP)
    body = (STORES / "calibration" / "calibrated.yaml").read_text()
    header = ("# configs/calibrated.yaml: written by benchmarks/validation_study.py --steps "
              "calibrate from\n# configs/rig.yaml in two granchain calibrate stages "
              "(docs/validation.md, \"c. The calibration\"):\n"
              f"#   stage 1 (the straight chain's data): contact.alpha_n.steel_steel = "
              f"{alpha:.4g} ± {stage1_se(stage1):.2g}\n#   stage 2 (below, from "
              "results/validation/rig-straight-fit.yaml = rig.yaml with stage 1's value):\n")
    CALIBRATED.write_text(header + body.replace("name: rig-straight-fit-calibrated",
                                                "name: calibrated"))
    print("wrote", CALIBRATED.relative_to(ROOT))


def stage1_se(report: dict) -> float:
    if "fitted" in report:
        return float(next(iter(report["fitted"].values()))["standard_error"])
    return float(report["keys"][0]["standard_error"])


# --- the prediction ---------------------------------------------------------------------------
PREDICT_MM = (11.4, 24.1)


# the calibration's two stages (docs/validation.md): the straight chain's data fit the steel
# contacts' damping (as the one value contact.alpha_n of a straight-only fit, which is
# contact.alpha_n.steel_steel of the full model), then the 40.5 mm data the guide keys
CALIBRATIONS = {STORES / "calibration-straight": {"contact.alpha_n": "contact.alpha_n.steel_steel"},
                STORES / "calibration": {}}


def fit_report(calibrations: dict[Path, dict[str, str]]
               ) -> tuple[dict[str, float], np.ndarray] | None:
    """(fitted key -> value, covariance) from ``granchain calibrate``'s calibration.json of
    each stage (cov = se_i se_j corr_ij within a stage; the stages taken as independent)."""
    values: dict[str, float] = {}
    blocks = []
    for folder, rename in calibrations.items():
        path = folder / "calibration.json"
        if not path.exists():
            return None
        report = json.loads(path.read_text())
        if "fitted" in report:  # {key: {value, standard_error, ...}} and the covariance
            values.update({rename.get(k, k): float(v["value"])
                           for k, v in report["fitted"].items()})
            blocks.append(np.array(report["covariance"], dtype=float))
            continue
        values.update({rename.get(k["key"], k["key"]): float(k["value"])
                       for k in report["keys"]})
        se = np.array([float(k["standard_error"]) for k in report["keys"]])
        blocks.append(np.outer(se, se) * np.array(report["correlations"], dtype=float))
    n = sum(len(b) for b in blocks)
    cov = np.zeros((n, n))
    i = 0
    for block in blocks:
        cov[i:i + len(block), i:i + len(block)] = block
        i += len(block)
    return values, cov


PREDICTED = ("energy_ratio", "max_deflection_m")  # at the curved offsets
STRAIGHT_PREDICTED = ("peak_force_N", "impulse_Ns")  # on the straight chain (straight=True)


def fit_bounds(calibrations: dict[Path, dict[str, str]]) -> dict[str, tuple[float, float]]:
    """fitted key -> (lo, hi) from the stages' calibration.json (where they record them)."""
    out = {}
    for folder, rename in calibrations.items():
        path = folder / "calibration.json"
        if path.exists():
            for k, v in json.loads(path.read_text()).get("fitted", {}).items():
                if "lo" in v and "hi" in v:
                    out[rename.get(k, k)] = (float(v["lo"]), float(v["hi"]))
    return out


def prediction_table(store: Path) -> dict[tuple[float, float], dict[str, float]]:
    table = summary_of(store)
    out = {}
    for _, r in table.iterrows():
        key = (round(r["offset_m"] * 1e3, 1), round(r["striker_mass_kg"] * 1e3, 1))
        out[key] = {q: float(r[q]) for q in PREDICTED + STRAIGHT_PREDICTED}
    return out


def step_prediction(config: Path, with_fit: bool, workers: int, rel_step: float,
                    stores: Path = STORES, out: Path = OUT,
                    calibrations: dict[Path, dict[str, str]] | None = None,
                    spread: dict[float, float] | None = None, straight: bool = False) -> None:
    """``config`` over the full matrix; with a fit (``calibrations``' stages, CALIBRATIONS),
    each fitted key stepped by ``rel_step`` (relative, at least 1e-2, of the value or of its
    standard error, whichever is larger) over the predicted
    offsets, and the covariance propagated: var = J C J^T, plus the deflection's intrinsic
    spread (``spread``, relative sd by striker: DEFLECTION_SPREAD, docs/accuracy.md). With
    ``straight`` also the straight chain's peak force and impulse at every striker."""
    name = config.stem
    spread = DEFLECTION_SPREAD if spread is None else spread
    base_store = stores / f"{name}-matrix.h5"
    if RUN["sweep"]:
        sweep(config, base_store, [], workers)
    base = prediction_table(base_store)
    fit = fit_report(CALIBRATIONS if calibrations is None else calibrations) \
        if with_fit else None
    predicted = {o: PREDICTED for o in PREDICT_MM}
    if straight:
        predicted[0.0] = STRAIGHT_PREDICTED
    jac: dict[str, dict] = {}
    if fit:
        values, cov = fit
        if rel_step < 1e-2:
            raise SystemExit("relative steps below 1e-2 give a Jacobian of noise")
        se = dict(zip(values, np.sqrt(np.diag(cov)), strict=True))
        bounds = fit_bounds(CALIBRATIONS if calibrations is None else calibrations)
        for key, value in values.items():
            # relative to the value, or to its standard error where the fit put it near 0
            # (a step of rel_step x 1e-11 m would be round-off); inwards from a bound
            h = float(rel_step * max(abs(value), se[key]))
            if value + h > bounds.get(key, (-math.inf, math.inf))[1]:
                h = -h
            store = stores / f"{name}-step-{key}.h5"
            if RUN["sweep"]:
                sweep(config, store, [f"offsets=[0 mm, {PREDICT_MM[0]} mm, {PREDICT_MM[1]} mm]",
                                      f"{key}={value + h!r}"], workers)
            stepped = prediction_table(store)
            jac[key] = {k: {q: (stepped[k][q] - base[k][q]) / h for q in predicted[k[0]]}
                        for k in stepped if k[0] in predicted}
    rows = []
    for (offset, mass), vals in sorted(base.items()):
        if offset not in predicted:
            continue
        row = {"offset_mm": offset, "striker_g": mass}
        for q in predicted[offset]:
            v = vals[q]
            var = 0.0
            if fit:
                keys = list(fit[0])
                j = np.array([jac[k][(offset, mass)][q] for k in keys])
                var = float(j @ fit[1] @ j)
            if q == "max_deflection_m":
                var += (spread[14.1 if mass < 100 else 678.0] * v) ** 2
            row[q] = v
            row[q + "_u"] = math.sqrt(var)
        rows.append(row)
    curved = [r for r in rows if r["offset_mm"] in PREDICT_MM]
    write_csv(out / f"prediction_{name}.csv", curved)
    lines = ["| M (g) | " + " | ".join(f"Δ = {o:g} mm: energy ratio | max deflection (mm)"
                                      for o in PREDICT_MM) + " |",
             "|---|" + "---|---|" * len(PREDICT_MM)]
    for mass in sorted({r["striker_g"] for r in curved}):
        cells = []
        for o in PREDICT_MM:
            r = next(x for x in curved if x["striker_g"] == mass and x["offset_mm"] == o)
            cells += [f"{r['energy_ratio']:.3f} ± {r['energy_ratio_u']:.3f}",
                      f"{r['max_deflection_m'] * 1e3:.3g} ± {r['max_deflection_m_u'] * 1e3:.2g}"]
        lines.append(f"| {mass:g} | " + " | ".join(cells) + " |")
    if straight:
        flat = [r for r in rows if r["offset_mm"] == 0.0]
        write_csv(out / f"prediction_{name}_straight.csv", flat)
        lines += ["", "The straight chain (Δ = 0):", "",
                  "| M (g) | peak force (N) | ∫F dt (mN s) |", "|---|---|---|"]
        lines += [f"| {r['striker_g']:g} | {r['peak_force_N']:.0f} ± {r['peak_force_N_u']:.0f} "
                  f"| {r['impulse_Ns'] * 1e3:.2f} ± {r['impulse_Ns_u'] * 1e3:.2f} |"
                  for r in flat]
    if fit:
        lines += ["", "Sensitivities (change per +1 standard error of each key, at 678 g): "
                  + "; ".join(f"{k}: ratio {jac[k][(o, 678.0)]['energy_ratio'] * se:+.4f}, "
                              f"δ {jac[k][(o, 678.0)]['max_deflection_m'] * se * 1e3:+.3f} mm "
                              f"(Δ = {o:g} mm)"
                              for k, se in zip(fit[0], np.sqrt(np.diag(fit[1])), strict=True)
                              for o in PREDICT_MM)]
    (out / f"prediction_{name}.md").write_text("\n".join(lines) + "\n")
    prediction_figure(base, curved, out / f"prediction_{name}.png")


def prediction_figure(base: dict, rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import colormaps
    from matplotlib.ticker import NullFormatter

    offsets = sorted({k[0] for k in base if k[0] > 0})
    cmap = colormaps["viridis"]
    with plt.rc_context(STYLE):
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(WIDTH, 2.8))
        for i, off in enumerate(offsets):
            colour = cmap(i / max(1, len(offsets) - 1) * 0.85)
            ks = sorted(k for k in base if k[0] == off)
            m = np.array([k[1] for k in ks])
            er = np.array([base[k]["energy_ratio"] for k in ks])
            md = np.array([base[k]["max_deflection_m"] for k in ks]) * 1e3
            pr = [r for r in rows if r["offset_mm"] == off]
            if pr:
                eu = np.array([r["energy_ratio_u"] for r in pr])
                du = np.array([r["max_deflection_m_u"] for r in pr]) * 1e3
                a1.fill_between(m, er - eu, er + eu, color=colour, alpha=0.25, lw=0)
                a2.fill_between(m, md - du, md + du, color=colour, alpha=0.25, lw=0)
            a1.plot(m, er, "o-", color=colour, label=f"Δ = {off:g} mm")
            a2.plot(m, md, "o-", color=colour, label=f"Δ = {off:g} mm")
        for r in read_data():
            if r["quantity"] == "energy_ratio":
                a1.errorbar(r["striker_mass_g"], r["value"], yerr=r["std"], fmt="k*", ms=6,
                            capsize=2)
            if r["quantity"] == "max_deflection":
                a2.errorbar(r["striker_mass_g"], r["value"], yerr=r["std"], fmt="k*", ms=6,
                            capsize=2)
        for ax in (a1, a2):
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xticks([14.1, 28.2, 56.5, 113, 226, 452, 678],
                          ["14.1", "28.2", "56.5", "113", "226", "452", "678"])
            ax.set_xlabel("striker mass M (g)")
        a2.set_yscale("log")
        a1.set_ylabel("energy ratio Ψ̄(Δ)/Ψ̄(0)")
        a2.set_ylabel("maximum guide deflection (mm)")
        a1.legend(title="model (band: ±1 u at 11.4, 24.1 mm); ★ measured, 40.5 mm",
                  fontsize=6, title_fontsize=6)
        fig.tight_layout()
        fig.savefig(path, dpi=DPI // 2)
        plt.close(fig)
    print("wrote", path.relative_to(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", default="paper,attribution,compare")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", type=Path, default=CALIBRATED if CALIBRATED.exists() else RIG)
    ap.add_argument("--no-fit", action="store_true",
                    help="predict without the fit's covariance (only the deflection's spread)")
    ap.add_argument("--rel-step", type=float, default=2e-2)
    ap.add_argument("--variants", default="", help="only these attribution variants")
    ap.add_argument("--tables-only", action="store_true",
                    help="write the tables and figures from the stores as they are")
    args = ap.parse_args()
    RUN["sweep"] = not args.tables_only
    os.chdir(ROOT)
    STORES.mkdir(parents=True, exist_ok=True)
    OUT.mkdir(parents=True, exist_ok=True)
    if args.variants:
        global VARIANTS
        VARIANTS = [VARIANT[n] for n in args.variants.split(",")]
    for step in args.steps.split(","):
        if step == "paper":
            step_paper(args.workers)
        elif step == "attribution":
            step_attribution(args.workers)
        elif step == "attribution-figure":
            attribution_figure_from_csv()
        elif step == "compare":
            step_compare()
        elif step == "calibrate":
            step_calibrate(args.workers)
        elif step == "prediction":
            step_prediction(args.config, not args.no_fit, args.workers, args.rel_step)
        else:
            raise SystemExit(f"unknown step {step!r}")


if __name__ == "__main__":
    main()
