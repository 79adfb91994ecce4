"""granchain show on an ensemble's store: its samples are one set of parameters, not one
variant each (issue 16 item 3)."""

from __future__ import annotations

import pytest
import yaml
from click.testing import CliRunner

from granchain_cli.main import cli

ENSEMBLE = {"name": "ensemble", "offsets": ["0 mm"], "striker": {"masses": ["14.1 g", "678 g"]},
            "uncertainty": {"samples": 4, "sampling": "lhs", "seed": 1, "inputs": {
                "striker.drop_height": {"normal": ["nominal", "0.5 mm"]}}}}
HEADER = "run_id            Δ mm   M g  striker.drop_height m  sample"

@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """An ensemble of 4 samples of a drop height about 1 cm, for 2 straight chain1d
    scenes, swept twice into one store: as configured and with contact.alpha_n = 0.05."""
    tmp = tmp_path_factory.mktemp("ensemble")
    config, path = tmp / "ensemble.yaml", tmp / "ensemble.h5"
    config.write_text(yaml.safe_dump(ENSEMBLE))
    for extra in ([], ["--set", "contact.alpha_n=0.05"]):
        r = CliRunner().invoke(cli, ["sweep", str(config), "-o", str(path), "--executor",
                                     "serial", *extra])
        assert r.exit_code == 0, r.output
    return path


def _show(*args: str) -> list[str]:
    r = CliRunner().invoke(cli, ["show", *args])
    assert r.exit_code == 0, r.output
    return r.stdout.splitlines()


def test_an_ensembles_samples_are_one_variant_a_changed_key_another(store):
    """issue 16 item 3: the 4 samples of each scene differ in their drawn drop height (and
    the impact speed it resolves to), which is the study point, not a parameter variant:
    show prints one table per sweep (alpha_n = 0.01 as configured, then 0.05), 8 runs each
    with samples 0-3 of both strikers, not one table per sample."""
    lines = _show(str(store))
    tables = [i for i, line in enumerate(lines) if line.startswith(HEADER)]
    assert [lines[i - 1] for i in tables] == ["contact.alpha_n = 0.01:",
                                             "contact.alpha_n = 0.05:"]
    for start in tables:
        rows = [line.split() for line in lines[start + 1:start + 9]]
        assert [(row[2], row[4]) for row in rows] == [
            (mass, str(k)) for mass in ("14.1", "678") for k in range(4)]
        assert lines[start + 9] == ""
    assert ("this store holds 2 parameter variants, differing in contact.alpha_n: each is "
            "reported on its own") in lines
    assert "contact.alpha_n = 0.05: 8 run(s) planned, 8 stored (8 ok, 0 failed), 0 missing." \
        in lines
    assert not any("striker.drop_height =" in line for line in lines)


def test_one_run_of_an_ensemble_names_only_its_real_variant(store):
    """issue 16 item 3: ``show STORE RUN_ID`` of a sample names the variant by the key the
    two sweeps differ in, not by the sample's drawn drop height."""
    csv = CliRunner().invoke(cli, ["show", str(store), "--format", "csv"]).stdout
    run_id = csv.splitlines()[1].split(",")[0]
    variant = [line for line in _show(str(store), run_id) if line.startswith("  variant:")]
    assert variant in (["  variant: contact.alpha_n = 0.01"],
                       ["  variant: contact.alpha_n = 0.05"])
