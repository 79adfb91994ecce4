"""The measured-data format (issue 17 item 1): the paper's CSV and sidecar read into SI, and
every bad file refused with one line naming the file, the row and the column."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from granchain.validation.data import DataError, load_data

# The paper's file and its sidecar, copied here byte for byte (from the shared data folder)
PAPER = Path(__file__).resolve().parent / "data" / "yang2012_measured.csv"
PAPER_CSV = PAPER.read_text()
PAPER_YAML = PAPER.with_suffix(".yaml").read_text()
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "yang2012_measured.csv"
HEADER = "quantity,offset_mm,striker_mass_g,value,std,unit,source\n"


def write(tmp_path: Path, csv: str, sidecar: str | None = PAPER_YAML, stem: str = "d") -> Path:
    path = tmp_path / f"{stem}.csv"
    path.write_text(csv)
    if sidecar is not None:
        (tmp_path / f"{stem}.yaml").write_text(sidecar)
    return path


def test_the_copies_here_are_the_papers_files():
    """issue 17 item 1: the tests read the paper's file as it is (where the shared copy is
    at hand, the copy here is byte for byte that file)."""
    if not SHARED.is_file():
        pytest.skip("the shared data folder is not beside this checkout")
    assert SHARED.read_text() == PAPER_CSV
    assert SHARED.with_suffix(".yaml").read_text() == PAPER_YAML


def test_the_papers_file_reads_into_si(tmp_path):
    """issue 17 item 1: every row of the paper's file, in SI, with the quantity mapped onto
    the registry's name and the std from the row or the sidecar's default (relative for a
    quantity with a unit, absolute for the ratio, relative and absolute in quadrature)."""
    data = load_data(write(tmp_path, PAPER_CSV))
    got = [(m.quantity, m.keys, m.value, m.std, m.std_from) for m in data.measurements]
    straight, curved = 0.0, 40.5e-3
    light, heavy = 14.1e-3, 0.678
    expected = [
        ("peak_force_N", (straight, light), 234.0, 0.05 * 234.0, "default"),
        ("peak_force_N", (curved, light), 202.0, 0.05 * 202.0, "default"),
        ("impulse_Ns", (straight, light), 1.55e-2, 0.05 * 1.55e-2, "default"),
        ("impulse_Ns", (curved, light), 1.50e-2, 0.05 * 1.50e-2, "default"),
        ("impulse_Ns", (straight, heavy), 0.360, 0.05 * 0.360, "default"),
        ("impulse_Ns", (curved, heavy), 0.156, 0.05 * 0.156, "default"),
        ("peak_force_N", (straight, heavy), 1301.0, 0.05 * 1301.0, "default"),
        ("peak_force_N", (curved, heavy), 1069.0, 0.05 * 1069.0, "default"),
        ("max_deflection_m", (curved, heavy), 1.86e-3, 0.163e-3, "row"),
        ("max_deflection_m", (curved, light), 0.027e-3,
         math.hypot(0.1 * 0.027e-3, 0.015e-3), "default"),
        ("energy_ratio", (curved, light), 0.71, 0.05, "default"),
        ("energy_ratio", (curved, heavy), 0.28, 0.05, "default"),
    ]
    assert len(got) == len(expected)
    for (q, keys, value, std, std_from), (eq, (off, mass), ev, es, ef) in zip(
            got, expected, strict=True):
        assert (q, std_from) == (eq, ef)
        assert keys == {"offsets": pytest.approx(off, abs=1e-15),
                        "striker.masses": pytest.approx(mass, rel=1e-12)}
        assert value == pytest.approx(ev, rel=1e-12)
        assert std == pytest.approx(es, rel=1e-12)
    assert data.conventions.as_dict() == {"preload": "subtract",
                                          "window": pytest.approx(1.2e-3, rel=1e-12),
                                          "arrival_at": pytest.approx(0.45e-3, rel=1e-12)}
    assert data.conventions.impulse_window == "analysis"
    assert data.scene_columns == ("offsets", "striker.masses")
    assert data.independent() == 12
    assert [m.line for m in data.measurements] == list(range(2, 14))


def test_dotted_config_keys_as_scene_columns_carry_their_units(tmp_path):
    """issue 17 item 1: any config key can be a scene column, its values with their unit."""
    csv = ("quantity,offset,materials.ptfe.youngs_modulus,gravity,contact.alpha_n.steel_guide,"
           "value,std,unit\npeak_force,40.5 mm,0.5 GPa,9.81 m/s^2,0.02,1.2,0.1,kN\n")
    (m,) = load_data(write(tmp_path, csv, None)).measurements
    assert m.keys == {"offsets": pytest.approx(0.0405), "materials.ptfe.youngs_modulus": 5e8,
                      "gravity": 9.81, "contact.alpha_n.steel_guide": 0.02}
    assert (m.value, m.std) == (pytest.approx(1200.0), pytest.approx(100.0))


@pytest.mark.parametrize("spec, value, std", [
    ("'5 %'", 200.0, 10.0),  # a percentage: relative
    ("0.05", 200.0, 10.0),  # a bare number for a quantity with a unit: relative
    ("2 N", 200.0, 2.0),  # a quantity with its unit: absolute
    ("{relative: 0.03, absolute: 4 N}", 200.0, 10.0),  # in quadrature: hypot(6, 4)... below
])
def test_default_uncertainties_relative_absolute_and_combined(tmp_path, spec, value, std):
    """issue 17 item 1: the sidecar's default uncertainty forms, and their combination in
    quadrature, sqrt((relative x value)^2 + absolute^2)."""
    sidecar = f"default_uncertainty:\n  peak_force: {spec}\n"
    (m,) = load_data(write(tmp_path, HEADER + f"peak_force,0,14.1,{value:g},,N,x\n",
                           sidecar)).measurements
    if "relative: 0.03" in spec:
        std = math.hypot(0.03 * value, 4.0)
    assert m.std == pytest.approx(std, rel=1e-12)


def test_a_bare_default_of_a_ratio_is_absolute(tmp_path):
    """issue 17 item 1: for a dimensionless quantity a bare number is its absolute
    uncertainty (the paper's energy_ratio: 0.05 means +- 0.05, not 5 % of 0.28)."""
    sidecar = "default_uncertainty: {energy_ratio: 0.05}\n"
    (m,) = load_data(write(tmp_path, HEADER + "energy_ratio,40.5,678,0.28,,1,x\n",
                           sidecar)).measurements
    assert m.std == 0.05


def _row(text: str) -> str:
    return HEADER + "peak_force,0,14.1,234,,N,ok\n" + text + "\n"


@pytest.mark.parametrize("csv, sidecar, message", [
    (_row("peak_forse,0,14.1,234,,N,x"), PAPER_YAML,
     "{csv}: row 2 (line 3), column quantity: unknown quantity 'peak_forse', expected one of "
     "peak_force, impulse, energy, energy_ratio, max_deflection, arrival, peak_time, preload "
     "(did you mean 'peak_force'?)"),
    (_row("peak_force,0,14.1,234,,Nwt,x"), PAPER_YAML,
     "{csv}: row 2 (line 3), column unit: expected a unit of a force (N); 'Nwt' is not a "
     "unit, got 'Nwt'"),
    (_row("impulse,0,14.1,0.0155,,N,x"), PAPER_YAML,
     "{csv}: row 2 (line 3), column unit: expected a unit of a momentum (N s), got 'N'"),
    (_row("peak_force,0,14.1,,,N,x"), PAPER_YAML,
     "{csv}: row 2 (line 3), column value: expected a number (in N), got an empty cell"),
    (_row("peak_force,0,14.1,2 3,,N,x"), PAPER_YAML,
     "{csv}: row 2 (line 3), column value: expected a number (in N), got '2 3'"),
    (_row("peak_force,0,14.1,234,-5,N,x"), PAPER_YAML,
     "{csv}: row 2 (line 3), column std: expected a positive standard uncertainty (in N), "
     "got '-5'"),
    (_row("peak_force,0,14.1,234,,N,x"), "default_uncertainty: {impulse: 0.05}\n",
     "{csv}: row 1 (line 2), column std: expected a standard uncertainty ({yaml} has no "
     "default_uncertainty for peak_force), got an empty cell"),
    (_row("peak_force,0,14.1 kg,234,,N,x"), PAPER_YAML,
     "{csv}: row 2 (line 3), column striker_mass_g: expected a number (in g, the column's "
     "unit), got '14.1 kg'"),
    (_row("peak_force,0,-14.1,234,,N,x"), PAPER_YAML,
     "{csv}: row 2 (line 3), column striker_mass_g: expected a positive value, got '-14.1'"),
    (_row("peak_force,0,14.1,234,,N"), PAPER_YAML,
     "{csv}: row 2 (line 3): 6 cells, the header has 7"),
    ("quantity,offset_mm,striker_mas_g,value,std,unit\npeak_force,0,14.1,234,,N\n", PAPER_YAML,
     "{csv}: line 1: column 'striker_mas_g': unknown column, expected quantity, value, std, "
     "unit, source, offset_<unit>, striker_mass_<unit> or a dotted config key (did you mean "
     "'striker_mass_<unit>'?)"),
    ("quantity,offset_kg,value,unit\npeak_force,0,234,N\n", PAPER_YAML,
     "{csv}: line 1: column 'offset_kg': the unit after offset_ must be a unit of length "
     "('kg' is not a unit of length (m))"),
    ("quantity,contact.alpha,value,unit\npeak_force,0,234,N\n", PAPER_YAML,
     "{csv}: line 1: column 'contact.alpha': unknown column, expected quantity, value, std, "
     "unit, source, offset_<unit>, striker_mass_<unit> or a dotted config key (did you mean "
     "'contact.alpha_n'?)"),
    ("quantity;offset_mm;value;unit\npeak_force;0;234;N\n", PAPER_YAML,
     "{csv}: line 1: one column 'quantity;offset_mm;value;unit', its names separated by ';': "
     "expected a comma-separated file (export it as CSV with ',' between cells)"),
    ("quantity,offset_mm,unit\npeak_force,0,N\n", PAPER_YAML,
     "{csv}: line 1: no column 'value' (the columns are quantity, value, unit, the scene "
     "keys, std and source)"),
    (_row(""), PAPER_YAML + "conventions: {preload: subtract}\n",
     "{yaml}: conventions: unknown key, expected one of source, sensor, deflection, notes, "
     "analysis, impulse_window, default_uncertainty"),
    (_row(""), "analysis: {preload: remove}\n",
     "{yaml}: analysis.preload: expected one of keep | subtract, got 'remove'"),
    (_row(""), "analysis: {windw: 1 ms}\n",
     "{yaml}: analysis.windw: unknown key, expected one of window, arrival_at, "
     "arrival_fraction, preload, signal, sensor_bandwidth (did you mean 'window'?)"),
    (_row(""), "analysis: {window: 1.2 kg}\n",
     "{yaml}: analysis.window: expected a time, got '1.2 kg': 'kg' is not a unit of time (s)"),
    (_row(""), "default_uncertainty: {peak_forc: 0.05}\n",
     "{yaml}: default_uncertainty.peak_forc: unknown quantity, expected one of peak_force, "
     "impulse, energy, energy_ratio, max_deflection, arrival, peak_time, preload (did you "
     "mean 'peak_force'?)"),
    (_row(""), "default_uncertainty: {max_deflection: {relativ: 0.1}}\n",
     "{yaml}: default_uncertainty.max_deflection.relativ: unknown key, expected relative or "
     "absolute (did you mean 'relative'?)"),
    (_row(""), "default_uncertainty: {max_deflection: {absolute: 0.015 N}}\n",
     "{yaml}: default_uncertainty.max_deflection.absolute: expected an absolute uncertainty "
     ">= 0, a length with its unit, got '0.015 N'"),
])
def test_bad_files_are_refused_with_one_line(tmp_path, csv, sidecar, message):
    """issue 17 item 1: each bad case's exact message: the file, the row (and its line) and
    the column, or the sidecar's key; what was expected and what was given."""
    path = write(tmp_path, csv, sidecar)
    with pytest.raises(DataError) as err:
        load_data(path)
    text = str(err.value)
    assert "\n" not in text
    assert text == message.format(csv=path, yaml=path.with_suffix(".yaml"))


def test_a_missing_file_and_an_empty_one(tmp_path):
    """issue 17 item 1: no file, or only a header, is one line too."""
    with pytest.raises(DataError, match=r"nope\.csv: measured-data file not found$"):
        load_data(tmp_path / "nope.csv")
    with pytest.raises(DataError, match=r"d\.csv: no measurements \(a header and no rows\)$"):
        load_data(write(tmp_path, HEADER))


@pytest.mark.parametrize("row, sidecar, message", [
    ("peak_force,0,14.1,1e308,12,N,x", None,
     "column value: expected a number (in N) of magnitude at most 1e+75 in SI units (beyond, "
     "the uncertainty arithmetic overflows), got '1e308'"),
    ("peak_force,0,14.1,1e306,12,kN,x", None,  # finite as written, 1e309 N in SI: inf
     "column value: expected a number (in kN) of magnitude at most 1e+75 in SI units "
     "(beyond, the uncertainty arithmetic overflows), got '1e306'"),
    ("peak_force,0,14.1,234,1e308,N,x", None,
     "column std: expected a standard uncertainty (in N) between 1e-75 and 1e+75 in SI units "
     "(beyond, the uncertainty arithmetic overflows), got '1e308'"),
    ("peak_force,0,14.1,234,1e-300,N,x", None,  # its square underflows to 0: u = 0
     "column std: expected a standard uncertainty (in N) between 1e-75 and 1e+75 in SI units "
     "(beyond, the uncertainty arithmetic overflows), got '1e-300'"),
    ("peak_force,0,14.1,234,,N,x", "default_uncertainty: {peak_force: 1e300 N}\n",
     "column std: expected a standard uncertainty: the sidecar's default gives 1e+300 in SI "
     "units for this value, outside 1e-75 to 1e+75 (beyond, the uncertainty arithmetic "
     "overflows), got an empty cell"),
])
def test_values_that_overflow_the_uncertainty_arithmetic_are_refused(tmp_path, row, sidecar,
                                                                     message):
    """issue 22 item 6: a value of 1e308 raised OverflowError (std**2 in the residual's
    uncertainty); with a std of 12 it printed a 300-digit z. A value or std beyond 1e75 in
    SI, or a std below 1e-75 (its square underflows), is one line naming the row and the
    column, as is one the sidecar's default gives."""
    path = write(tmp_path, HEADER + row + "\n", sidecar)
    with pytest.raises(DataError) as err:
        load_data(path)
    assert str(err.value) == f"{path}: row 1 (line 2), {message}"


def test_an_overflowing_value_is_one_line_from_compare_and_calibrate(tmp_path):
    """issue 22 item 6: the command line says it in one line, exit 2, no traceback, for
    compare and for calibrate (which reads the data before running anything)."""
    from click.testing import CliRunner

    from granchain_cli.main import cli

    path = write(tmp_path, HEADER + "peak_force,0,14.1,1e308,12,N,x\n", None)
    config = tmp_path / "c.yaml"
    config.write_text("name: c\noffsets: [0 mm]\nstriker: {masses: [14.1 g]}\n"
                      "solver: {model: chain1d}\n")
    line = (f"granchain: error: {path}: row 1 (line 2), column value: expected a number (in "
            "N) of magnitude at most 1e+75 in SI units (beyond, the uncertainty arithmetic "
            "overflows), got '1e308'\n")
    for args in (["compare", str(tmp_path / "none.h5"), str(path)],
                 ["calibrate", str(config), str(path), "--fit", "contact.alpha_n=0.001:0.1",
                  "-o", str(tmp_path / "cal")]):
        r = CliRunner().invoke(cli, args, prog_name="granchain")
        assert (r.exit_code, r.stderr) == (2, line), args
    assert not (tmp_path / "cal").exists()
