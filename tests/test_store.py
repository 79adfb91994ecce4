"""Store safety: layout and versions, one writer (refuse or --wait), foreign and damaged files,
``granchain store check`` and salvage."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numba
import numpy as np
import pytest
from click.testing import CliRunner

from granchain import __version__
from granchain.config import load_config
from granchain.executors import SerialExecutor
from granchain.scene import NUMERICS_VERSION
from granchain.store import (
    LAYOUT,
    LAYOUT_VERSION,
    Store,
    StoreError,
    StoreWriter,
    check_store,
    lock_path,
    shards_dir,
)
from granchain.sweep import run_sweep
from granchain_cli.main import cli

SMOKE = "configs/smoke.yaml"
GRANCHAIN = str(Path(sys.executable).parent / "granchain")


@pytest.fixture(scope="module")
def smoke_store(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("store") / "smoke.h5"
    run_sweep(load_config(SMOKE), path, SerialExecutor())
    return path


def _fingerprint(path: Path) -> tuple[bytes, int]:
    return path.read_bytes(), path.stat().st_mtime_ns


def test_layout_and_versions_are_recorded(smoke_store):
    s = Store(smoke_store)
    expected = {"granchain_version": __version__, "numerics_version": NUMERICS_VERSION,
                "numpy_version": np.__version__, "numba_version": numba.__version__,
                "h5py_version": h5py.__version__}
    root = s.attrs()
    assert root["layout"] == LAYOUT and root["layout_version"] == LAYOUT_VERSION
    assert expected.items() <= root.items()
    for rid in s.run_ids():
        run = s.run(rid)
        assert expected.items() <= run.attrs.items()
        assert run.units["t"] == "s" and run.time_bases["sensor_force"] == "t"
    with h5py.File(smoke_store, "r") as f:
        assert sorted(x.decode() for x in f["summary"]["run_id"]) == s.run_ids()


def _foreign(path: Path, **attrs) -> Path:
    with h5py.File(path, "w") as f:
        f.create_dataset("data", data=np.arange(3))
        for k, v in attrs.items():
            f.attrs[k] = v
    return path


@pytest.mark.parametrize("attrs, message", [
    ({}, "not a granchain store"),
    ({"layout": "something-else", "layout_version": 1}, "not a granchain store"),
    ({"layout": LAYOUT, "layout_version": 99, "granchain_version": "9.0"},
     "store layout version 99 (written by granchain 9.0)"),
])
def test_foreign_or_newer_store_is_refused_untouched(tmp_path, attrs, message):
    path = _foreign(tmp_path / "other.h5", **attrs)
    before = _fingerprint(path)
    with pytest.raises(StoreError, match=re.escape(message)):
        Store(path)
    r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(path), "-j", "1"])
    assert r.exit_code == 2 and message in r.output and r.output.count("\n") == 1
    assert _fingerprint(path) == before


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_damaged_file_gives_one_clear_line(tmp_path, smoke_store, damage):
    path = tmp_path / "bad.h5"
    data = smoke_store.read_bytes()
    path.write_bytes({"truncate": data[: len(data) // 2], "garbage": b"not hdf5 \x00\xff" * 100,
                      "empty": b""}[damage])
    with pytest.raises(StoreError, match="not a readable HDF5 file"):
        Store(path)
    for args in (["show", str(path)], ["sweep", SMOKE, "-o", str(path), "-j", "1"]):
        r = CliRunner().invoke(cli, args)
        assert r.exit_code == 2, r.output
        assert r.output.count("\n") == 1 and "granchain store check" in r.output
        assert "Traceback" not in r.output
    r = CliRunner().invoke(cli, ["store", "check", str(path)])
    assert r.exit_code == 1 and "cannot be opened" in r.output


def test_check_and_salvage_a_store_with_a_damaged_run(tmp_path, smoke_store):
    path = tmp_path / "hurt.h5"
    path.write_bytes(smoke_store.read_bytes())
    shutil.copytree(shards_dir(smoke_store), shards_dir(path))
    (shard,) = shards_dir(path).iterdir()  # one sweep, one shard
    with h5py.File(shard, "r") as f:
        victim = sorted(f["runs"])[0]
        info = f["runs"][victim]["contact_forces"].id.get_chunk_info(0)
    with open(shard, "r+b") as fh:  # overwrite the compressed bytes of one chunk
        fh.seek(info.byte_offset)
        fh.write(b"\xff" * info.size)
    rep = check_store(path)
    assert list(rep.damaged) == [victim] and len(rep.ok) == 2 and not rep.intact

    r = CliRunner().invoke(cli, ["store", "check", str(path)])
    assert r.exit_code == 1
    assert "2 readable run(s): 2 ok" in r.output and "1 damaged" in r.output and victim in r.output

    new = tmp_path / "saved.h5"
    r = CliRunner().invoke(cli, ["store", "check", str(path), "--salvage", str(new)])
    assert f"{new}: 2 intact run(s) salvaged" in r.output
    saved = Store(new)
    assert sorted(saved.run_ids()) == sorted(rep.ok)
    orig = Store(smoke_store)
    for rid in rep.ok:
        np.testing.assert_array_equal(saved.run(rid).arrays["sensor_force"],
                                      orig.run(rid).arrays["sensor_force"])
    r = CliRunner().invoke(cli, ["store", "check", str(new)])
    assert r.exit_code == 0
    r = CliRunner().invoke(cli, ["store", "check", str(path), "--salvage", str(new)])
    assert r.exit_code == 2 and "already exists" in r.output


def test_second_writer_is_refused_or_waits(tmp_path, smoke_store):
    path = tmp_path / "busy.h5"
    path.write_bytes(smoke_store.read_bytes())
    before = _fingerprint(path)
    with StoreWriter(path):
        r = CliRunner().invoke(cli, ["sweep", SMOKE, "-o", str(path), "-j", "1"])
        assert r.exit_code == 2 and r.output.count("\n") == 1
        assert "another sweep (pid" in r.output and "--wait" in r.output
        assert _fingerprint(path) == before
        with pytest.raises(StoreError, match="another sweep"):
            with StoreWriter(path, wait=0.3):
                pass
        waiter = subprocess.Popen([GRANCHAIN, "sweep", SMOKE, "-o", str(path), "--wait",
                                   "--set", "striker.masses=[14.1 g, 21.2 g]", "-j", "1"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # hold the lock until the waiter says it waits (however slow its start-up is)
        seen = []
        while not any("waiting for the sweep with pid" in line for line in seen):
            line = waiter.stderr.readline()
            assert line, "the waiter ended without waiting: " + "".join(seen)
            seen.append(line)
        time.sleep(0.5)
        assert waiter.poll() is None  # still waiting for the lock
    out, err = waiter.communicate(timeout=120)
    err = "".join(seen) + err
    assert waiter.returncode == 0, err
    assert "waiting for the sweep with pid" in err
    assert "1 run(s) done, 1 already stored" in out
    assert lock_path(path).exists()


def test_readers_see_journal_runs_before_the_commit(tmp_path):
    path = tmp_path / "j.h5"
    with StoreWriter(path, commit_interval=1e9) as w:
        outcome = run_sweep(load_config(SMOKE, ["striker.masses=[678 g]"]), w,
                            SerialExecutor())
        (rid,) = (r.run_id for r in outcome.done)
        assert not path.exists()  # nothing committed yet
        s = Store(path)
        assert s.run_ids() == [rid] and list(s.summary["status"]) == ["ok"]
        assert s.run(rid).arrays["t"][0] == 0.0
        assert check_store(path).journal == [rid]
    assert Store(path).run_ids() == [rid] and check_store(path).journal == []


class _WarningExecutor(SerialExecutor):
    """Serial, adding a physics warning to each result as a model level would; keeps each
    result's warnings as the driver received them."""

    def __init__(self) -> None:
        self.received: dict[str, list[str]] = {}

    def map_unordered(self, fn, items, limit=None, lost=None):
        for scene, result in super().map_unordered(fn, items, limit, lost):
            result.warnings.append(f"test contact: Hertz peak pressure p0 = "
                                   f"{scene.striker.mass * 1e5:.3g} GPa passes the onset of "
                                   "yield of steel_440c")
            self.received[result.run_id] = list(result.warnings)
            yield scene, result


def test_the_driver_stores_the_scene_and_run_warnings(tmp_path):
    """issue 13 (warnings plumbing): the sweep stores scene.warnings + result.warnings with
    each run (attribute ``warnings``, JSON; ``n_warnings``); show lists them."""
    import dataclasses
    import json

    cfg = load_config(SMOKE, ["striker.masses=[14.1 g, 28.2 g]"])
    config_warning = "striker.masses: 14.1 g is lighter than any striker of the paper"
    scenes = (cfg.scenes[0].replace(warnings=(config_warning,)), cfg.scenes[1])
    cfg = dataclasses.replace(cfg, scenes=scenes)
    path = tmp_path / "w.h5"
    executor = _WarningExecutor()
    outcome = run_sweep(cfg, path, executor)
    light, heavy = (r.run_id for r in outcome.done)
    s = Store(path)
    fake_light = "test contact: Hertz peak pressure p0 = 1.41e+03 GPa passes the onset of " \
        "yield of steel_440c"
    fake_heavy = fake_light.replace("1.41e+03", "2.82e+03")
    # the config's warnings first, then the run's own (the level's, then ours), each once
    stored_light = [config_warning, *executor.received[light]]
    assert s.run(light).warnings == stored_light and fake_light in stored_light
    assert json.loads(s.run(light).attrs["warnings"]) == stored_light
    assert s.run(heavy).warnings == executor.received[heavy]
    assert executor.received[heavy][-1] == fake_heavy
    summary = s.summary.set_index("run_id")
    assert summary.loc[light, "n_warnings"] == len(stored_light)
    assert summary.loc[heavy, "n_warnings"] == len(executor.received[heavy])
    assert s.run(light).attrs["n_warnings"] == len(stored_light)

    runner = CliRunner()
    one = runner.invoke(cli, ["show", str(path), light])
    assert one.exit_code == 0, one.output
    listed = "".join(f"  {w}\n" for w in stored_light)
    assert f"warnings ({len(stored_light)}):\n{listed}" in one.output
    table = runner.invoke(cli, ["show", str(path)])
    assert table.exit_code == 0, table.output
    assert "2 of 2 stored run(s) carry warnings." in table.output
    # the two test warnings differ only in their number: one line, its range
    assert ("  test contact: Hertz peak pressure p0 = 1.41e+03–2.82e+03 GPa passes the onset "
            "of yield of steel_440c; on 2 runs (Δ = 0 mm: M = 14.1, 28.2 g)") in table.output
    assert f"  {config_warning}; on {light} (Δ = 0 mm, M = 14.1 g)" in table.output


def test_docs_state_the_current_numerics_version():
    """issue 13 item 12 (docs/store.md's numerics version): the root attribute's row names
    granchain.scene.NUMERICS_VERSION as the current one."""
    text = (Path(__file__).parents[1] / "docs" / "store.md").read_text()
    (row,) = [line for line in text.splitlines() if line.startswith("| `numerics_version` |")]
    newest = re.search(r"hashed into every run id \((\d+):", row)
    assert newest is not None and int(newest.group(1)) == NUMERICS_VERSION
