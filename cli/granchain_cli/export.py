"""granchain export STORE [RUN_ID] --csv FILE | --netcdf FILE: histories as CSV or netCDF."""

from __future__ import annotations

import sys

import click

from granchain_cli.options import OneLineCommand, UsageLine, store_argument
from granchain_cli.show import check_replica, pick_run, selection_options


@click.command("export", cls=OneLineCommand)
@store_argument
@click.argument("run_id", required=False)
@selection_options
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False), default=None,
              help="CSV file for one run's histories on t; histories on another time base "
                   "(the guide's t_guide) go to FILE's stem + .<base>.csv beside it.")
@click.option("--netcdf", "netcdf_path", type=click.Path(dir_okay=False), default=None,
              help="netCDF-4 file of the summary over the axes and the histories, one group "
                   "per time base (every run, or the one chosen); needs granchain[xarray].")
@click.option("--partial", is_flag=True,
              help="Accept an export of a damaged store that leaves out the runs that "
                   "cannot be read (named on stderr): exit 0 instead of 1.")
def command(store, run_id, offset, mass, replica, csv_path, netcdf_path, partial) -> None:
    """Write one run's time histories as CSV, or the store (or one run) as netCDF.

    The run: RUN_ID (any unique prefix of a run id), or --offset and --mass; required for
    --csv, optional for --netcdf. CSV columns are headed 'name [unit]'; a 2-D history such
    as contact_forces gives one column per contact, 'name[j] [unit]'. Every value is
    written in the shortest form that reads back to the same float. Slower time bases are
    not interpolated: they get their own file. The netCDF file (docs/store.md) holds the
    groups /summary, /histories/<time base> (runs padded with NaN) and /extrema, each of
    the runs that read in full: a run of a damaged store that cannot be read is left out
    of every group and named, and the export exits 1 (0 with --partial).
    """
    from granchain.store import Store, refuse_writing_over_a_store

    if csv_path is None and netcdf_path is None:
        raise UsageLine("granchain export: give --csv FILE (one run) or --netcdf FILE "
                        "(see: granchain export --help)")
    if run_id is None:
        check_replica("export", replica, offset, mass)
    for option, path in (("--csv", csv_path), ("--netcdf", netcdf_path)):
        if path is not None:
            refuse_writing_over_a_store(option, path, store)
    chosen = run_id is not None or offset is not None or mass is not None
    left_out: dict[str, str] = {}
    with Store(store) as s:
        rid = pick_run(s, "export", run_id, offset, mass, replica) \
            if csv_path is not None or chosen else None
        if netcdf_path is not None:
            from granchain.netcdf import require_xarray, store_datasets, write_netcdf

            require_xarray()
            data = store_datasets(s, run_ids=None if rid is None else [rid])
            click.echo(str(write_netcdf(data, netcdf_path)))
            left_out = data.left_out
    if netcdf_path is not None and left_out:
        from granchain.store import listing

        click.echo(f"granchain: warning: {store}: {netcdf_path} leaves out {len(left_out)} "
                   f"run(s) that cannot be read ({listing(sorted(left_out), 4)}); the full "
                   "list: granchain store check "
                   f"{store}" + ("" if partial else "; exit 1 (--partial accepts it)"),
                   err=True)
        if not partial:
            sys.exit(1)
    if csv_path is not None:
        from granchain.report.export import export_csv

        for path in export_csv(store, rid, csv_path):
            click.echo(str(path))
