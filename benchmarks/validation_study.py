"""Issue 17's study (docs/validation.md, "The study"): the model against the measurements of
Yang, Dunatunga & Daraio (2012) in ../shared/data, mechanism by mechanism.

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
* ``prediction``: a config (configs/calibrated.yaml, else configs/rig.yaml) over the paper's
  full matrix, and the energy ratio and maximum deflection at Delta = 11.4 and 24.1 mm, with
  the fit's covariance (from the calibration's report, when there is one) propagated by
  finite differences: docs/validation/prediction.csv, prediction.png.

    .venv/bin/python benchmarks/validation_study.py [--steps paper,attribution,prediction]
        [--workers 2] [--config configs/calibrated.yaml] [--calibration DIR]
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
import yaml  # noqa: E402

from granchain.energy import split_of  # noqa: E402
from granchain.report.figures import DPI, STYLE, WIDTH  # noqa: E402
from granchain.store import open_store  # noqa: E402

DATA = ROOT.parent / "shared/data/yang2012_measured.csv"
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

# data quantity -> (summary column, factor from the data's unit to SI)
QUANTITIES = {"peak_force": ("peak_force_N", 1.0), "impulse": ("impulse_Ns", 1.0),
              "max_deflection": ("max_deflection_m", 1e-3), "energy_ratio": ("energy_ratio", 1.0)}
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


def run_variant(v: Variant, workers: int) -> Path:
    store = STORES / f"{v.name}.h5"
    sweep(v.config, store, DATA_SCENES + v.sets, workers)
    return store


# --- the data -------------------------------------------------------------------------------
def read_data() -> list[dict]:
    """The measurements with their standard uncertainty: the row's std, else the sidecar's
    default (relative; for max_deflection the relative and absolute parts in quadrature)."""
    defaults = yaml.safe_load(SIDECAR.read_text())["default_uncertainty"]
    rows = []
    with DATA.open() as f:
        for row in csv.DictReader(f):
            value = float(row["value"])
            if row["std"]:
                std = float(row["std"])
            elif row["quantity"] == "max_deflection":
                d = defaults["max_deflection"]
                absolute = float(d["absolute"].split()[0])  # "0.015 mm", the data's unit
                std = math.hypot(d["relative"] * value, absolute)
            elif row["quantity"] == "energy_ratio":
                std = float(defaults["energy_ratio"])
            else:
                std = float(defaults[row["quantity"]]) * value
            rows.append({"quantity": row["quantity"], "offset_mm": float(row["offset_mm"]),
                         "striker_mass_g": float(row["striker_mass_g"]), "value": value,
                         "std": std, "unit": row["unit"]})
    return rows


def summary_of(store: Path):
    table = open_store(store).summary
    return table[table["status"] == "ok"]


def model_value(table, quantity: str, offset_mm: float, mass_g: float) -> float:
    column, factor = QUANTITIES[quantity]
    hit = table[np.isclose(table["offset_m"], offset_mm * 1e-3)
                & np.isclose(table["striker_mass_kg"], mass_g * 1e-3)]
    return float(hit[column].iloc[0]) / factor if len(hit) else math.nan


def against_data(store: Path) -> list[dict]:
    """Every measurement with the model's value, the miss (model - data) in % and in
    standard uncertainties (the data's, and for the deflection also the model's spread)."""
    table = summary_of(store)
    out = []
    for row in read_data():
        m = model_value(table, row["quantity"], row["offset_mm"], row["striker_mass_g"])
        std = row["std"]
        if row["quantity"] == "max_deflection":
            std = math.hypot(std, DEFLECTION_SPREAD[row["striker_mass_g"]] * m)
        out.append({**row, "model": m, "miss_percent": 100 * (m - row["value"]) / row["value"],
                    "miss_sigma": (m - row["value"]) / std, "std_used": std})
    return out


def write_csv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    print("wrote", path.relative_to(ROOT))


def markdown_table(rows: list[dict], columns: dict[str, str]) -> str:
    lines = ["| " + " | ".join(columns.values()) + " |",
             "|" + "---|" * len(columns)]
    for r in rows:
        cells = []
        for k in columns:
            v = r[k]
            cells.append(f"{v:.4g}" if isinstance(v, float) else str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# --- the energy account ----------------------------------------------------------------------
CHAIN_CONTACTS = ("striker_bead", "bead_bead", "bead_sensor")


def energy_split(store: Path, run_id: str) -> dict[str, float]:
    """Where the impact energy went over the run, as fractions of 1/2 M v0^2: the contacts'
    dissipation (chain contacts; bead-guide normal dashpots; bead-guide tangential dashpots
    and sliding), the guides' Maxwell arms, the top slider, and what is left at t_end
    (kinetic, contact, guide strain and gravity energy, and the balance's error)."""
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

    visco = last("energy_dissipated_viscoelastic")
    slider = last("energy_dissipated_top_slider")
    structural = last("energy_dissipated_structural")
    dissipated = chain + guide_normal + guide_tangential + visco + slider + structural
    return {"chain_contacts": chain / impact, "bead_guide_normal": guide_normal / impact,
            "bead_guide_tangential_sliding": guide_tangential / impact,
            "viscoelastic": visco / impact, "top_slider": slider / impact,
            "structural": structural / impact, "left_at_t_end": 1.0 - dissipated / impact,
            "t_end_s": float(run.attrs["meta_t_end"])}


# --- steps ----------------------------------------------------------------------------------
def step_paper(workers: int) -> None:
    rows = against_data(run_variant(VARIANT["paper"], workers))
    write_csv(OUT / "paper_vs_data.csv", rows)
    print(markdown_table(rows, COMPARE_COLUMNS))


COMPARE_COLUMNS = {"quantity": "quantity", "offset_mm": "Δ (mm)", "striker_mass_g": "M (g)",
                   "value": "data", "std_used": "u", "model": "model", "unit": "unit",
                   "miss_percent": "miss (%)", "miss_sigma": "miss (u)"}
ATTR_QUANTITIES = {"peak_force_N": "peak force (N)", "impulse_Ns": "∫F dt (N s)",
                   "energy_ratio": "energy ratio", "max_deflection_m": "max deflection (m)"}


def step_attribution(workers: int) -> None:
    rows, splits = [], []
    for v in VARIANTS:
        store = run_variant(v, workers)
        table = summary_of(store)
        for mass in STRIKERS_G:
            curved = table[np.isclose(table["offset_m"], CURVED_MM * 1e-3)
                           & np.isclose(table["striker_mass_kg"], mass * 1e-3)]
            straight = table[np.isclose(table["offset_m"], 0.0)
                             & np.isclose(table["striker_mass_kg"], mass * 1e-3)]
            if curved.empty:
                print(f"{v.name}: no ok run at {mass:g} g", flush=True)
                continue
            c = curved.iloc[0]
            row = {"variant": v.name, "label": v.label, "group": v.group, "striker_g": mass,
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
    write_csv(OUT / "attribution.csv", rows)
    write_csv(OUT / "energy_split.csv", splits)
    attribution_figure(rows)


def attribution_figure(rows: list[dict]) -> None:
    """Each variant's value of the four quantities relative to its reference (the full model
    for "off", the paper's model for "on"), per striker, with the data's value marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = {(r["quantity"], r["striker_mass_g"]): r for r in read_data()
            if r["offset_mm"] == CURVED_MM}
    keys = {"peak_force_N": "peak_force", "impulse_Ns": "impulse",
            "energy_ratio": "energy_ratio", "max_deflection_m": "max_deflection"}
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(2, 4, figsize=(WIDTH, 5.2), sharey=True)
        for i, mass in enumerate(STRIKERS_G):
            sel = [r for r in rows if r["striker_g"] == mass]
            names = [r["label"] for r in sel]
            y = np.arange(len(sel))
            for j, (q, title) in enumerate(ATTR_QUANTITIES.items()):
                ax = axes[i, j]
                factor = 1e3 if q == "max_deflection_m" else 1.0
                vals = np.array([r[q] for r in sel]) * factor
                colours = ["0.2" if r["group"] in ("paper", "full") else
                           ("tab:blue" if r["group"] == "on" else "tab:red") for r in sel]
                ax.barh(y, vals, color=colours, height=0.7)
                d = data.get((keys[q], mass))
                if d is not None:
                    ax.axvspan(d["value"] - d["std"], d["value"] + d["std"], color="tab:green",
                               alpha=0.25, lw=0)
                    ax.axvline(d["value"], color="tab:green", lw=1.0, label="measured ± u")
                if q == "max_deflection_m":
                    ax.set_xscale("log")
                ax.set_title(f"{title.replace('(m)', '(mm)')}, {mass:g} g")
                ax.set_yticks(y, names)
                ax.invert_yaxis() if j == 0 and i == 0 else None
        axes[0, 0].legend(loc="lower right")
        fig.suptitle(f"Mechanism attribution at Δ = {CURVED_MM} mm: dark = reference models, "
                     "blue = switched on alone in the paper's model, red = switched off alone "
                     "from the full model", fontsize=7)
        fig.tight_layout()
        fig.savefig(OUT / "attribution.png", dpi=DPI // 2)
        plt.close(fig)
    print("wrote", (OUT / "attribution.png").relative_to(ROOT))


def comparison_figure(results: dict[str, list[dict]], path: Path) -> None:
    """Model against data: each measurement's value (normalised by the data) with the data's
    standard uncertainty as an error bar, one marker per model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    markers = ("o", "s", "^", "D")
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(WIDTH, 3.0))
        first = next(iter(results.values()))
        x = np.arange(len(first))
        ax.errorbar(x, np.ones(len(first)), yerr=[r["std_used"] / r["value"] for r in first],
                    fmt="_", color="tab:green", capsize=3, label="measured ± u")
        for k, (name, rows) in enumerate(results.items()):
            ax.plot(x + 0.12 * (k + 1), [r["model"] / r["value"] for r in rows],
                    markers[k % len(markers)], label=name)
        ax.set_yscale("log")
        ax.set_xticks(x, [f"{r['quantity']}\n{r['offset_mm']:g} mm, {r['striker_mass_g']:g} g"
                          for r in first], rotation=60, ha="right")
        ax.set_ylabel("model / measured")
        ax.legend()
        fig.tight_layout()
        fig.savefig(path, dpi=DPI // 2)
        plt.close(fig)
    print("wrote", path.relative_to(ROOT))


def step_compare_figure() -> None:
    results = {}
    for name, label in (("paper", "paper's model"), ("rig", "full model (rig.yaml)"),
                        ("calibrated", "calibrated")):
        store = STORES / f"{name}.h5"
        if store.exists():
            rows = against_data(store)
            results[label] = rows
            write_csv(OUT / f"{name}_vs_data.csv", rows)
    comparison_figure(results, OUT / "model_vs_data.png")


# --- the prediction ---------------------------------------------------------------------------
PREDICT_MM = (11.4, 24.1)


def fit_report(calibration: Path) -> tuple[dict[str, float], np.ndarray] | None:
    """(fitted key -> value, covariance) from a calibration's JSON report, if there is one."""
    path = calibration / "calibration.json"
    if not path.exists():
        return None
    report = json.loads(path.read_text())
    keys = list(report["fitted"])
    values = {k: float(report["fitted"][k]["value"]) for k in keys}
    cov = np.array(report["covariance"], dtype=float)
    return values, cov


def prediction_table(store: Path) -> dict[tuple[float, float], dict[str, float]]:
    table = summary_of(store)
    out = {}
    for _, r in table.iterrows():
        key = (round(r["offset_m"] * 1e3, 1), round(r["striker_mass_kg"] * 1e3, 1))
        out[key] = {"energy_ratio": float(r["energy_ratio"]),
                    "max_deflection_m": float(r["max_deflection_m"])}
    return out


def step_prediction(config: Path, calibration: Path | None, workers: int,
                    rel_step: float) -> None:
    """``config`` over the full matrix; with a fit, each fitted key stepped by ``rel_step``
    (relative, at least 1e-2) over the predicted offsets, and the covariance propagated:
    var = J C J^T, plus the deflection's intrinsic spread (docs/accuracy.md)."""
    name = config.stem
    base_store = STORES / f"{name}-matrix.h5"
    sweep(config, base_store, [], workers)
    base = prediction_table(base_store)
    fit = fit_report(calibration) if calibration else None
    jac: dict[str, dict] = {}
    if fit:
        values, cov = fit
        if rel_step < 1e-2:
            raise SystemExit("relative steps below 1e-2 give a Jacobian of noise")
        for key, value in values.items():
            h = rel_step * abs(value)
            store = STORES / f"{name}-step-{key}.h5"
            sweep(config, store, [f"offsets=[0 mm, {PREDICT_MM[0]} mm, {PREDICT_MM[1]} mm]",
                                  f"{key}={value + h!r}"], workers)
            stepped = prediction_table(store)
            jac[key] = {k: {q: (stepped[k][q] - base[k][q]) / h for q in base[k]}
                        for k in stepped if k[0] in PREDICT_MM}
    rows = []
    for (offset, mass), vals in sorted(base.items()):
        if offset not in PREDICT_MM:
            continue
        row = {"offset_mm": offset, "striker_g": mass}
        for q, v in vals.items():
            var = 0.0
            if fit:
                keys = list(fit[0])
                j = np.array([jac[k][(offset, mass)][q] for k in keys])
                var = float(j @ fit[1] @ j)
            if q == "max_deflection_m":
                spread = DEFLECTION_SPREAD[14.1] if mass < 100 else DEFLECTION_SPREAD[678.0]
                var += (spread * v) ** 2
            row[q] = v
            row[q + "_u"] = math.sqrt(var)
        rows.append(row)
    write_csv(OUT / f"prediction_{name}.csv", rows)
    prediction_figure(base, rows, OUT / f"prediction_{name}.png")


def prediction_figure(base: dict, rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import colormaps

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
            ax.set_xlabel("striker mass M (g)")
        a2.set_yscale("log")
        a1.set_ylabel("energy ratio Ψ̄(Δ)/Ψ̄(0)")
        a2.set_ylabel("maximum guide deflection (mm)")
        a1.legend(title="model (band: ±1 u); ★ measured at 40.5 mm", fontsize=6)
        fig.tight_layout()
        fig.savefig(path, dpi=DPI // 2)
        plt.close(fig)
    print("wrote", path.relative_to(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", default="paper,attribution,compare")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", type=Path, default=CALIBRATED if CALIBRATED.exists() else RIG)
    ap.add_argument("--calibration", type=Path, default=None,
                    help="the calibration's output folder (its calibration.json)")
    ap.add_argument("--rel-step", type=float, default=2e-2)
    ap.add_argument("--variants", default="", help="only these attribution variants")
    args = ap.parse_args()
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
        elif step == "compare":
            step_compare_figure()
        elif step == "prediction":
            step_prediction(args.config, args.calibration, args.workers, args.rel_step)
        else:
            raise SystemExit(f"unknown step {step!r}")


if __name__ == "__main__":
    main()
