"""granchain sweep CONFIG: expand the run matrix, run it, write the store."""

from __future__ import annotations

import sys
from pathlib import Path

import click
from granchain_cli.options import set_option, workers_option


@click.command("sweep")
@click.argument("config", type=click.Path(path_type=str))
@click.option("-o", "--output", "store", type=click.Path(dir_okay=False), default=None,
              help="HDF5 store (default: results/<name>.h5).")
@workers_option
@click.option("--executor", type=click.Choice(["pool", "serial", "dask"]), default="pool",
              show_default=True, help="Where runs execute.")
@click.option("--scheduler", default=None, help="dask scheduler address (with --executor dask).")
@click.option("--retry-failed", is_flag=True, help="Run again the runs stored as failed.")
@set_option
def command(config, store, workers, executor, scheduler, retry_failed, overrides) -> None:
    """Run every scene of CONFIG not yet in the store (resumes a stopped sweep)."""
    from granchain.config import load_config
    from granchain.executors import make_executor
    from granchain.sweep import run_sweep
    from granchain.tools.progress import Progress

    cfg = load_config(config, overrides)
    store = store or str(Path("results") / f"{cfg.name}.h5")
    progress = Progress()
    ex = make_executor(executor, workers, scheduler)
    try:
        outcome = run_sweep(cfg, store, ex, retry_failed, on_result=progress.update)
    except KeyboardInterrupt:
        progress.close()
        click.echo(f"\ninterrupted: finished runs are in {store}; run the same command again "
                   "to resume", err=True)
        sys.exit(130)
    finally:
        ex.close()
    progress.close()
    failed = outcome.failed
    click.echo(f"{store}: {len(outcome.done)} run(s) done, {outcome.skipped} already stored, "
               f"{len(failed)} failed")
    if failed:
        click.echo(f"see the errors with: granchain show {store}", err=True)
        sys.exit(1)
