"""A user's text file, read in one place (granchain.text_files) for configs, measured data
and its sidecar: a directory, a missing file, one too big and one that is not text are each
one line naming the file, in each kind's words (issue 17 item 1)."""

from __future__ import annotations

import pytest

from granchain import text_files
from granchain.config import ConfigError, read_yaml
from granchain.validation.data import DataError, load_data


def _cases(tmp_path, name: str) -> dict[str, object]:
    binary = tmp_path / f"bin.{name}"
    binary.write_bytes(b"\xff\xfe\x00name: x\n")
    big = tmp_path / f"big.{name}"
    big.write_text("#" * 2_000_001)
    return {"directory": tmp_path, "missing": tmp_path / f"nope.{name}", "binary": binary,
            "big": big}


def _refusals(read, error: type[Exception], cases: dict[str, object]) -> dict[str, str]:
    """The message of ``error`` that ``read`` raises on each case's file."""
    out = {}
    for case, path in cases.items():
        with pytest.raises(error) as exc:
            read(path)
        out[case] = str(exc.value)
    return out


def test_config_files_keep_their_messages(tmp_path):
    """issue 17 item 1: read_yaml's refusals through the shared reader, word for word."""
    cases = _cases(tmp_path, "yaml")
    assert _refusals(read_yaml, ConfigError, cases) == {
        "directory": f"{tmp_path}: a directory, not a config file (give a YAML file, e.g. "
                     "configs/paper.yaml)",
        "missing": f"{cases['missing']}: config file not found",
        "binary": f"{cases['binary']}: not a text file",
        "big": f"{cases['big']}: 2 MB, more than a config can be (1 MB)",
    }


def test_measured_data_and_sidecars_keep_their_messages(tmp_path, monkeypatch):
    """issue 17 item 1: load_data's refusals of the CSV and of its sidecar, word for word
    (the size limit lowered to 1 MB here, so that the test writes 2 MB, not 20)."""
    monkeypatch.setattr("granchain.validation.data.DATA_FILE",
                        text_files.TextFile("measured-data file", 1_000_000))
    monkeypatch.setattr("granchain.validation.data.SIDECAR_FILE",
                        text_files.TextFile("data sidecar", 1_000_000))
    cases = _cases(tmp_path, "csv")
    assert _refusals(load_data, DataError, cases) == {
        "directory": f"{tmp_path}: a directory, not a measured-data file",
        "missing": f"{cases['missing']}: measured-data file not found",
        "binary": f"{cases['binary']}: not a UTF-8 text file",
        "big": f"{cases['big']}: 2 MB, more than a measured-data file can be (1 MB)",
    }
    good = tmp_path / "good.csv"
    good.write_text("quantity,offset_mm,striker_mass_g,value,unit\npeak_force,0,14.1,300,N\n")
    with pytest.raises(DataError) as exc:
        load_data(good, sidecar=tmp_path / "nope.yaml")
    assert str(exc.value) == f"{tmp_path / 'nope.yaml'}: data sidecar not found"


def test_a_device_or_a_fifo_is_named_as_such(tmp_path):
    """issue 22 item 6: /dev/null (a character device) and a FIFO were 'not found' (and a
    FIFO beside the data as its sidecar was skipped in silence): each is now one line
    saying what it is, for a config, a data file, a sidecar given and one beside the CSV;
    nothing is opened (reading a FIFO would block)."""
    import os

    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    for path, what in (("/dev/null", "a character device"), (fifo, "a FIFO (named pipe)")):
        with pytest.raises(ConfigError) as exc:
            read_yaml(path)
        assert str(exc.value) == (f"{path}: {what}, not a config file (give a YAML file, e.g. "
                                  "configs/paper.yaml)")
        with pytest.raises(DataError) as exc:
            load_data(path)
        assert str(exc.value) == f"{path}: {what}, not a measured-data file"
    good = tmp_path / "good.csv"
    good.write_text("quantity,offset_mm,striker_mass_g,value,std,unit\n"
                    "peak_force,0,14.1,300,10,N\n")
    for sidecar in ("/dev/null", fifo):
        with pytest.raises(DataError) as exc:
            load_data(good, sidecar=sidecar)
        assert str(exc.value).startswith(f"{sidecar}: ") and ", not a data sidecar" in \
            str(exc.value)
    beside = tmp_path / "pipe.csv"
    beside.write_text(good.read_text())
    with pytest.raises(DataError) as exc:
        load_data(beside)  # its sidecar pipe.yaml is the FIFO
    assert str(exc.value) == f"{fifo}: a FIFO (named pipe), not a data sidecar"
    assert text_files.special_file(good) is None and text_files.special_file(tmp_path) is None
    assert text_files.special_file(tmp_path / "missing") is None
