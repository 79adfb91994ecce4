"""granchain compare STORE OTHER [-o DIR]: one store against another, or against measured data.

OTHER is a second store (granchain.report.compare), or a measured-data CSV (a ``.csv`` file:
granchain.validation, the validation issue's side).
"""

from __future__ import annotations

from pathlib import Path

import click

from granchain_cli.options import OneLineCommand, store_argument


def _default_dir(store: str, other: str) -> Path:
    return Path("reports") / f"compare-{Path(store).stem}-{Path(other).stem}"


@click.command("compare", cls=OneLineCommand)
@store_argument
@click.argument("other", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Folder for the table and figure (default: "
                   "reports/compare-<store>-<other>/).")
@click.option("--x", "x_key", metavar="KEY", default=None,
              help="Store against store: draw the differences against KEY (striker_mass_kg, "
                   "offset_m or a matrix axis key; default: the one with most values).")
def command(store, other, out_dir, x_key) -> None:
    """Compare STORE with OTHER: a second store, or a measured-data CSV file.

    Two stores: scenes are matched by their parameters. The keys whose values the stores
    share nothing of (say contact.alpha_n 0.01 against 0.05) are what is compared; every
    other key (offset, striker mass, matrix axes, replica, sample ...) must be equal. Prints
    and writes the relative difference (OTHER - STORE) / |STORE| of every derived quantity
    of each matched scene (compare.csv, compare.png) and the runs left unmatched on either
    side (unmatched.csv).
    """
    out = Path(out_dir) if out_dir else _default_dir(store, other)
    _check_arguments(store, other)
    if _is_csv(other):
        _with_data(store, other, out)
        return
    from granchain.report.compare import compare_stores, format_comparison, write_comparison

    comparison = compare_stores(store, other)
    written = write_comparison(comparison, out, x_key)
    click.echo(format_comparison(comparison))
    for name, path in written.items():
        click.echo(f"{name}: {path}")


def _is_csv(path: str) -> bool:
    return path.lower().endswith(".csv")


def _check_arguments(store: str, other: str) -> None:
    """One line for arguments compare cannot take as they are: a device or FIFO (named, and
    not opened: reading one blocks or never ends), and a CSV file where STORE goes."""
    from granchain.errors import GranchainError
    from granchain.report.compare import is_hdf5
    from granchain.text_files import special_file

    for path, expected in ((store, "a granchain store"),
                           (other, "a granchain store or a measured-data .csv file")):
        special = special_file(path)
        if special is not None:
            raise GranchainError(f"{path}: {special}, not {expected}")
    if _is_csv(store) and _is_csv(other):
        raise GranchainError(f"compare: both arguments are CSV files ({store}, {other}): the "
                             "first, STORE, must be a granchain store (.h5), the measured data "
                             f"second: granchain compare STORE.h5 {other}")
    if _is_csv(store) and Path(other).is_file() and is_hdf5(Path(other)):
        raise GranchainError(f"compare: {store} is a CSV file and {other} a store: STORE, the "
                             "first argument, must be the store, the measured data second: "
                             f"granchain compare {other} {store}")


def _with_data(store: str, data: str, out: Path) -> None:
    """STORE against the measurements of a data CSV (granchain.validation)."""
    from granchain.errors import GranchainError

    try:
        from granchain.validation.compare import compare_with_data
    except ImportError:
        raise GranchainError(f"{data}: measured-data comparison needs granchain.validation "
                             "(not in this granchain)") from None
    for line in compare_with_data(store, data, out).lines:  # the table, then what it wrote
        click.echo(line)
