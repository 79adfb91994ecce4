"""Configs: units to SI, defaults, overrides, matrix expansion, one-line errors."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import granchain
from granchain.config import ConfigError, apply_overrides, build_config, load_config
from granchain.units import UnitError, to_si
from granchain_cli.main import cli


@pytest.mark.parametrize("text, kind, si", [
    ("9.53 mm", "length", 9.53e-3), ("14.1 g", "mass", 14.1e-3), ("1 MHz", "frequency", 1e6),
    ("200 GPa", "pressure", 200e9), ("1.2 ms", "time", 1.2e-3), (0.5, "length", 0.5),
    ("7800 kg/m^3", "density", 7800.0), ("565 g", "mass", 0.565),
])
def test_units_convert_to_si(text, kind, si):
    assert to_si(text, kind) == si


@pytest.mark.parametrize("text, kind", [("3 kg", "length"), ("fast", "speed"), (True, "mass")])
def test_units_refuse_wrong_dimension(text, kind):
    with pytest.raises(UnitError):
        to_si(text, kind)


def test_paper_config_resolves_to_si_and_expands_the_matrix():
    cfg = load_config("configs/paper.yaml")
    assert len(cfg.scenes) == 4 * 13
    assert {round(s.offset * 1e3, 1) for s in cfg.scenes} == {0.0, 11.4, 24.1, 40.5}
    s = cfg.scenes[0]
    assert s.beads.radius == 9.53e-3 and s.beads.mass == 28.2e-3
    assert s.striker.impact_velocity == pytest.approx(math.sqrt(2 * 9.81 * 0.01))
    assert s.guides.material.youngs_modulus == 0.46e9
    assert s.contact.alpha_t == pytest.approx(0.1)
    assert len({sc.run_id for sc in cfg.scenes}) == 52


def test_set_overrides_parse_yaml_values_and_dotted_keys():
    raw = apply_overrides({"name": "x"}, ["striker.masses=[10 g, 20 g]", "beads.count=5"])
    cfg = build_config(raw)
    assert [s.striker.mass for s in cfg.scenes] == [0.01, 0.02]
    assert cfg.scenes[0].beads.count == 5


def test_guide_elements_auto_follows_the_bead_count():
    """auto = 3 (N - 1), at least 4: three elements per bead diameter of chain height."""
    def elements(**guides_and_beads):
        raw = {"beads": {"count": guides_and_beads.pop("count", 21)}, "guides": guides_and_beads}
        return build_config(raw).scenes[0]

    paper = elements()
    assert paper.guides.elements == 60  # the paper's mesh, converged to 4e-4 in Ψ̄
    assert paper.run_id == elements(elements=60).run_id == elements(elements="auto").run_id
    assert [elements(count=n).guides.elements for n in (1, 3, 210, 2000)] == [4, 6, 627, 5997]
    assert elements(count=2000, elements=40).guides.elements == 40  # an integer is kept
    cfg = build_config(apply_overrides({}, ["beads.count=210", "guides.elements=auto"]))
    assert cfg.scenes[0].guides.elements == 627
    with pytest.raises(ConfigError, match="guides.elements: expected an integer"):
        build_config({"guides": {"elements": "many"}})


def test_run_id_ignores_the_config_name_but_not_the_physics():
    a = build_config({"name": "a", "striker": {"masses": ["14.1 g"]}}).scenes[0]
    b = build_config({"name": "b", "striker": {"masses": [0.0141]}}).scenes[0]
    c = build_config({"name": "a", "striker": {"masses": ["14.2 g"]}}).scenes[0]
    assert a.run_id == b.run_id != c.run_id


@pytest.mark.parametrize("raw, needle", [
    ({"beads": {"radiuss": 1}}, "beads.radiuss: unknown key (did you mean 'beads.radius'?)"),
    ({"striker": {"masses": ["-3 g"]}}, "striker.masses[0]: expected a positive value"),
    ({"materials": {"steel_440c": {"poisson_ratio": 0.5}}},
     "materials.steel_440c.poisson_ratio: expected a Poisson ratio in (-1, 0.5), got 0.5"),
    ({"beads": {"radius": "3 kg"}}, "beads.radius: expected a length, got '3 kg'"),
    ({"solver": {"model": "fem"}}, "solver.model: expected one of auto | chain1d"),
])
def test_config_errors_name_key_expectation_and_value(raw, needle):
    with pytest.raises(ConfigError) as info:
        build_config({"name": "x", **raw}, "cfg.yaml")
    assert needle in str(info.value)
    assert str(info.value).startswith("cfg.yaml: ")


@pytest.mark.parametrize("yaml_text, needle", [
    ("beads:\n  radiuss: 1\n", "unknown key"),
    ("striker:\n  masses: [-3 g]\n", "expected a positive value"),
    ("materials:\n  steel_440c: {poisson_ratio: 0.6}\n", "Poisson ratio"),
    ("beads: {radius: 3 parsecs per fortnight}\n", "beads.radius"),
    ("beads: [1, 2\n", "not valid YAML"),
])
def test_cli_config_errors_are_one_line_exit_2_without_traceback(tmp_path, yaml_text, needle):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml_text)
    result = CliRunner().invoke(cli, ["sweep", str(cfg), "-o", str(tmp_path / "s.h5")])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "bad.yaml" in lines[0]
    assert "Traceback" not in result.output
    assert not (tmp_path / "s.h5").exists()


@pytest.mark.parametrize("shape, count, too_far", [("sine", 3, 0.012), ("clamped", 3, 0.012),
                                                   ("arc", 2, 0.006)])
def test_offset_limit_is_where_the_inner_guide_would_fold(shape, count, too_far):
    """The guides are offset curves at R + R_G from the centre line: a centre line bent
    tighter than that folds the inner guide. The limit quoted by the error is that offset."""
    from granchain import geometry

    def scene(offset):
        return build_config({"beads": {"count": count}, "guides": {"shape": shape},
                             "offsets": [offset]}).scenes[0]

    reach = 9.53e-3 + 6.35e-3
    with pytest.raises(ConfigError, match="fold over itself") as err:
        scene(too_far)
    limit = float(str(err.value).split("below ")[1].split(" mm")[0]) * 1e-3
    for ok in (0.98 * limit, 0.9 * limit):
        s = scene(ok)
        h = geometry.chain_height(shape, ok, count, s.beads.radius)
        assert geometry.max_curvature(shape, ok, h) * reach < 1.0


def test_a_vanishing_offset_gives_the_straight_chain_height():
    # hypothesis found it: an offset too small to shorten the chain in floating point must
    # not break the bracket of the height's root solve (config load checks the fold)
    from granchain import geometry

    straight = 2 * 9.53e-3 * 20
    for offset in (2.225073858507e-311, 1e-300):
        assert geometry.chain_height("sine", offset, 21, 9.53e-3) == straight
        assert build_config({"offsets": [offset]}).scenes[0].offset == offset
    assert geometry.chain_height("sine", 40.5e-3, 21, 9.53e-3) < straight


def test_solver_choices_and_integrator_checks_follow_the_model_registry():
    from granchain.config import SCHEMA
    from granchain.models import registry
    from granchain.scene import level_for

    assert SCHEMA["solver"]["model"].choices == ("auto", *registry.LEVELS)
    assert SCHEMA["solver"]["integrator"].choices == tuple(registry.INTEGRATORS)
    for level in registry.LEVELS.values():
        for integrator in registry.INTEGRATORS:
            raw = {"striker": {"masses": ["14.1 g"]},
                   "solver": {"model": level.name, "integrator": integrator}}
            if level.scope is not None:  # dem3d-fe: the four-tube holder it models
                raw["guides"] = {"tubes_per_side": 2, "tube_angle": "45 deg"}
            if integrator in level.integrators:
                scene = build_config(raw).scenes[0]
                assert level_for(scene) is level
                continue
            with pytest.raises(ConfigError) as info:
                build_config(raw, "cfg.yaml")
            runs_on = " and ".join(f"{lv.name}, {lv.description}," for lv in
                                   registry.LEVELS.values() if integrator in lv.integrators)
            assert (f"solver.integrator: expected {registry.either(level.integrators)} "
                    f"({integrator} runs on {runs_on} only) with "
                    f"solver.model {level.name}, got {integrator!r}") in str(info.value)


@pytest.mark.parametrize("offset, rigid, level", [(0.0, False, "chain1d"), (0.0, True, "chain1d"),
                                                  (0.0114, True, "dem2d"),
                                                  (0.0114, False, "dem-fe")])
def test_auto_picks_the_cheapest_registered_level_that_holds_the_scene(offset, rigid, level):
    from granchain.models import registry
    from granchain.models.base import select_level
    from granchain.scene import level_for, levels_holding

    scene = build_config({"offsets": [offset], "guides": {"rigid": rigid}}).scenes[0]
    assert level_for(scene).name == select_level(scene) == level
    holding = [lv.name for lv in levels_holding(scene)]
    # every level holds a straight chain; the 3-D holder only the four tubes it models
    runs = [lv.name for lv in registry.LEVELS.values() if not lv.refusals(scene)]
    assert holding == (runs if offset == 0 else [level])
    assert runs == ["chain1d", "dem2d", "dem-fe"]


PACKAGE = Path(granchain.__file__).resolve().parent
PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def with_declaration(tmp_path: Path, section: str, line: str, probe: str) -> dict:
    """Run ``probe`` (Python that prints one JSON line; ``PAPER`` is the paper config's path)
    in a fresh interpreter on a copy of the package whose scene section ``section`` has
    ``line`` as its first field: a key declared once, as a contributor would add it."""
    shutil.copytree(PACKAGE, tmp_path / "granchain", ignore=shutil.ignore_patterns("__pycache__"))
    scene_py = tmp_path / "granchain" / "scene.py"
    head = f"class {section}:\n"
    text = scene_py.read_text()
    assert text.count(head) == 1
    scene_py.write_text(text.replace(head, f"{head}    {line}\n"))
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", f"PAPER = {str(PAPER)!r}\n{probe}"],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


NEW_KEY_PROBE = """
import json
from granchain.config import KNOWN_KEYS, ConfigError, load_config
from granchain.scene import Solver
paper, on = load_config(PAPER), load_config(PAPER, ["solver.probe=true"])
try:
    load_config(PAPER, ["solver.probe=3"])
except ConfigError as exc:
    error = str(exc)
print(json.dumps({"known": "solver.probe" in KNOWN_KEYS, "error": error,
                  "field": Solver.__dataclass_fields__["probe"].type,
                  "default": sorted({s.solver.probe for s in paper.scenes}),
                  "set": sorted({s.solver.probe for s in on.scenes}),
                  "ids": [s.run_id for s in paper.scenes],
                  "ids_set": [s.run_id for s in on.scenes]}))
"""


def test_a_key_declared_once_on_its_scene_field_reaches_the_scene(tmp_path):
    got = with_declaration(tmp_path, "Solver", 'probe: bool = setting("bool", False)',
                           NEW_KEY_PROBE)
    assert got["known"] and got["field"] == "bool"
    assert got["default"] == [False] and got["set"] == [True]
    assert got["error"].endswith("solver.probe: expected true or false, got 3")


def test_loading_a_config_imports_no_model_module_nor_numba():
    # the registry names the levels' modules; they (and numba) load only when a level runs
    probe = ("import sys; from granchain.config import load_config; load_config(PAPER); "
             "print([m for m in ('numba', 'granchain.models.chain1d', 'granchain.models.dem')"
             " if m in sys.modules])")
    r = subprocess.run([sys.executable, "-c", f"PAPER = {str(PAPER)!r}; {probe}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"




@pytest.mark.slow
def test_the_sobol_design_fits_its_own_output_limit():
    """configs/paper_sobol.yaml's histories, every level's declared ones (the 2-D levels'
    contact_forces included), pass the 1 GB default and fit its own 2 GB: its N = 8 prefix,
    an eighth of the design's distinct runs (Saltelli's rows of N are the first rows of 2N),
    times 8. Loading a config checks its limit: paper_scatter is loaded here, the other
    shipped configs where tests/test_record_end.py loads them."""
    from granchain.models.base import run_plan

    path = Path(__file__).resolve().parents[1] / "configs" / "paper_sobol.yaml"
    scenes = load_config(path, ["sensitivity.samples=8"]).scenes
    unique = {scene.run_id: scene for scene in scenes}.values()
    assert len(unique) == 2688 // 8
    total = 8 * sum(run_plan(scene).output_bytes for scene in unique)
    assert scenes[0].solver.max_output_size == 2e9
    assert 1e9 < total < 1.6e9
    load_config(path.with_name("paper_scatter.yaml"))  # the other one test_record_end skips
