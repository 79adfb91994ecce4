"""Sobol' sensitivity indices over the inputs of an ``uncertainty:`` section (SALib).

``sensitivity: {method: sobol, samples: N, second_order: false}`` replaces the ensemble's
rows by Saltelli's design on the unit cube (SALib.sample.sobol.sample, scrambled with the
uncertainty section's seed): N (2D + 2) rows with second-order indices, N (D + 2) without,
for D uncertain inputs. Row k is sample k of every scene (common random numbers, as for
an ensemble), mapped through each input's inverse CDF (granchain.study.uncertainty), so the
indices are those of the inputs' distributions, not of the unit cube. SALib.analyze.sobol
then gives each derived quantity's first-order S1 and total ST indices with bootstrap
confidence intervals (docs/uncertainty.md).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from granchain.schema import ConfigError, Origins, shown
from granchain.study.uncertainty import MAX_SAMPLES, Uncertainty, check_power_of_two

METHODS = ("sobol",)
CONFIDENCE = 0.95  # of the indices' confidence intervals (bootstrap over the N samples)
RESAMPLES = 1000  # bootstrap resamples of SALib.analyze.sobol
INDEX_COLUMNS = ("S1", "S1_conf", "ST", "ST_conf")


@dataclass(frozen=True)
class Sensitivity:
    """A validated ``sensitivity:`` section."""

    method: str
    samples: int  # Saltelli's N, a power of 2
    second_order: bool

    def rows_per_sample(self, inputs: int) -> int:
        """Rows of Saltelli's design per base sample: 2D + 2 (second order), else D + 2."""
        return 2 * inputs + 2 if self.second_order else inputs + 2

    def rows(self, inputs: int) -> int:
        return self.samples * self.rows_per_sample(inputs)


def parse_sensitivity(raw: Any, origins: Origins | str = "<config>") -> Sensitivity:
    """``sensitivity: sobol`` or ``{method: sobol, samples: N, second_order: bool}``."""
    origins = origins if isinstance(origins, Origins) else Origins(origins)

    def fail(key: str, expected: str, got: Any) -> ConfigError:
        return ConfigError(f"{origins.of(key)}: {key}: expected {expected}, got {shown(got)}")

    if isinstance(raw, str):
        raw = {"method": raw}
    if not isinstance(raw, Mapping):
        raise fail("sensitivity", "a mapping {method: sobol, samples: N, second_order: "
                   "true | false}", raw)
    known = ("method", "samples", "second_order")
    for k in raw:
        if k not in known:
            raise ConfigError(f"{origins.of(f'sensitivity.{k}')}: sensitivity.{k}: unknown "
                              f"key (expected {', '.join(known)})")
    method = raw.get("method", "sobol")
    if method not in METHODS:
        raise fail("sensitivity.method", "one of " + " | ".join(METHODS), method)
    samples = raw.get("samples", 64)
    if isinstance(samples, bool) or not isinstance(samples, int) or not \
            2 <= samples <= MAX_SAMPLES:
        raise fail("sensitivity.samples", f"Saltelli's N, an integer 2 to {MAX_SAMPLES}",
                   samples)
    check_power_of_two(samples, "sensitivity.samples", origins,
                       "(Saltelli's design is built on Sobol' points, balanced in powers of "
                       "2 only)")
    second = raw.get("second_order", False)
    if not isinstance(second, bool):
        raise fail("sensitivity.second_order", "true or false", second)
    return Sensitivity(method=method, samples=samples, second_order=second)


def problem(keys: Sequence[str]) -> dict:
    """SALib's problem on the unit cube: the inputs' distributions are applied afterwards."""
    return {"num_vars": len(keys), "names": list(keys), "bounds": [[0.0, 1.0]] * len(keys)}


def saltelli_cube(uq: Uncertainty, sens: Sensitivity) -> np.ndarray:
    """Saltelli's design on the unit cube, (N (2D + 2) or N (D + 2), D) rows, seeded."""
    from SALib.sample import sobol as saltelli

    return saltelli.sample(problem(uq.keys), sens.samples, calc_second_order=sens.second_order,
                           scramble=True, seed=uq.seed)


def design(uq: Uncertainty, sens: Sensitivity | None) -> np.ndarray:
    """The unit-cube rows u_k of every scene: Saltelli's with a sensitivity section, else
    the ensemble's (``uncertainty.samples`` rows)."""
    return saltelli_cube(uq, sens) if sens is not None else uq.unit_cube()


def sobol_indices(keys: Sequence[str], y: Sequence[float], sens: Sensitivity,
                  seed: int = 0) -> pd.DataFrame:
    """S1, S1_conf, ST, ST_conf (95 % confidence half-widths) per input of one quantity
    ``y`` over Saltelli's rows in order. A base sample whose block holds a missing value
    (NaN: a failed run, or a ratio without its straight partner) is left out whole; the
    table's ``attrs``: N (the base samples used), D, runs (the rows used)."""
    from SALib.analyze import sobol as analyze

    d = len(keys)
    block = sens.rows_per_sample(d)
    y = np.asarray(y, dtype=float)
    if y.size != sens.rows(d):
        raise ValueError(f"{y.size} values for Saltelli's {sens.rows(d)} rows "
                         f"(N = {sens.samples}, D = {d})")
    blocks = y.reshape(sens.samples, block)
    complete = blocks[np.all(np.isfinite(blocks), axis=1)]
    n = len(complete)
    out = pd.DataFrame(np.nan, index=pd.Index(list(keys), name="input"),
                       columns=list(INDEX_COLUMNS))
    if n >= 2 and np.var(complete) > 0:
        with warnings.catch_warnings():  # SALib warns about N not a power of 2 after drops
            warnings.simplefilter("ignore")
            result = analyze.analyze(problem(keys), complete.ravel(),
                                     calc_second_order=sens.second_order,
                                     num_resamples=RESAMPLES, conf_level=CONFIDENCE,
                                     seed=seed)
        for col in INDEX_COLUMNS:
            out[col] = np.asarray(result[col], dtype=float)
    out.attrs = {"N": n, "D": d, "runs": n * block,
                 "variance": float(np.var(complete, ddof=1)) if n > 1 else math.nan}
    return out


# --- from a store ----------------------------------------------------------------------------

# The derived quantities whose indices are computed: Store.summary columns (SI), with the
# scenes they exist for (the ratio and the deflection: curved scenes only).
QUANTITIES = (("energy_ratio", True), ("max_deflection_m", True), ("energy_J", False),
              ("peak_force_N", False))


def saltelli_configs(attrs: Mapping[str, Mapping]) -> list[dict]:
    """The distinct stored configs (raw mappings) of ``attrs``' runs that hold a sensitivity
    section, in the order first met; of configs that differ only in Saltelli's N, the one
    of the largest N."""
    import json

    from granchain.study.uncertainty import stored_configs

    # a design extended to a larger N (its first rows are the smaller N's): the largest only
    largest: dict[str, dict] = {}
    for raw in (r for r in stored_configs(attrs) if "sensitivity" in r):
        sens = raw["sensitivity"] if isinstance(raw["sensitivity"], Mapping) else {}
        rest = json.dumps({**raw, "sensitivity": {k: v for k, v in sens.items()
                                                  if k != "samples"}}, sort_keys=True,
                          default=str)
        have = largest.get(rest)
        if have is None or _samples(raw) > _samples(have):
            largest[rest] = raw
    return list(largest.values())


def _samples(raw: Mapping) -> int:
    sens = raw.get("sensitivity")
    return int(sens.get("samples", 0)) if isinstance(sens, Mapping) else 0


def has_saltelli_design(store: Any) -> bool:
    """Whether a store holds runs of a config with a sensitivity section (the report draws
    the indices then: granchain.report.sensitivity.write_sensitivity)."""
    return bool(saltelli_configs(store.run_attrs()))


