"""granchain calibrate CONFIG DATA.csv --fit KEY=LO:HI: fit the keys no measurement fixes."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from granchain_cli.options import (
    OneLineCommand,
    StoreFile,
    check_executor,
    echo_config_warnings,
    executor_options,
    set_option,
    wait_option,
)
from granchain_cli.stopping import checked, resume_command, stopping


@click.command("calibrate", cls=OneLineCommand)
@click.argument("config", type=click.Path(path_type=str))
@click.argument("data", type=click.Path(path_type=str))
@click.option("--fit", "fits", multiple=True, required=True, metavar="KEY=LO:HI",
              help="A config key to fit and its bounds with their unit, e.g. "
                   "contact.alpha_n=0.005:0.2 or 'materials.ptfe.youngs_modulus=0.3 GPa:0.7 "
                   "GPa'. Repeatable.")
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=str),
              default=None, help="Folder of the results (default: results/<name>-calibration).")
@click.option("--store", "store", type=StoreFile(), default=None,
              help="The store every evaluation runs into (default: DIR/calibration.h5); "
                   "running again resumes it.")
@click.option("--diff-step", type=float, default=1e-2, show_default=True,
              help="Relative finite-difference step of the Jacobian (at least 1e-2: the "
                   "maximum deflection is chaotic at smaller perturbations).")
@click.option("--max-evaluations", type=click.IntRange(min=1), default=None,
              help="Stop after this many evaluations of the model (the start, each step's "
                   "and each Jacobian column's; one read back from the store counts), the "
                   "result the one of least cost so far (\"stopped at the evaluation "
                   "limit\"). Default: no limit but scipy's (100 steps per key).")
@click.option("--cost-tolerance", type=float, default=None,
              help="Stop when a step lowers the cost by less than this fraction of it "
                   "(scipy's ftol; default 1e-3): the maximum deflection's intrinsic "
                   "spread makes the cost noisy at the 1e-3 level, so a finer tolerance "
                   "never stops a fit that includes it.")
@click.option("--allow-undetermined", is_flag=True, default=False,
              help="Write calibrated.yaml even when the data do not determine some fitted "
                   "key (a singular value of the scaled Jacobian below 1e-6 of the largest; "
                   "such a key is reported without a standard error). Without it, "
                   "calibrated.yaml is not written and the exit status is 1.")
@executor_options
@wait_option
@set_option
def command(config, data, fits, out_dir, store, diff_step, max_evaluations, cost_tolerance,
            allow_undetermined, workers, executor, scheduler, wait, overrides) -> None:
    """Fit the --fit keys of CONFIG to the measurements of DATA.csv (its sidecar DATA.yaml
    beside it) by bounded least squares on the residuals in standard uncertainties.

    Each evaluation runs exactly the scenes the data needs into one store; equal parameters
    give equal run ids, so a stopped calibration resumes and nothing runs twice. Writes
    DIR/calibrated.yaml (CONFIG with the fitted keys set), calibration.md, calibration.json
    and the calibrated model's data comparison (docs/validation.md). Exit status: 0 done,
    1 done but a fitted key is not determined by the data (calibrated.yaml not written
    without --allow-undetermined), 2 bad input, 130/143/129 interrupted (Ctrl-C / SIGTERM /
    SIGHUP; run again to resume).
    """
    from granchain.config import load_config
    from granchain.executors import make_executor
    from granchain.validation.calibrate import (
        CALIBRATED_NAME,
        COST_TOLERANCE,
        NOT_DETERMINED,
        STORE_NAME,
        calibrate,
    )

    check_executor("calibrate", executor, scheduler)
    cfg = load_config(config, overrides)
    echo_config_warnings(cfg.warnings)
    out = Path(out_dir) if out_dir else Path("results") / f"{cfg.name}-calibration"

    def tell(ev) -> None:
        values = ", ".join(f"{k} = {v:.6g}" for k, v in ev.values.items())
        click.echo(f"evaluation {ev.number}: {values}: cost {ev.cost:.6g} ({ev.ran} of "
                   f"{ev.runs} run(s) run)", err=True)

    store = store or str(out / STORE_NAME)
    ex = make_executor(executor, workers, scheduler)
    with stopping(f"every finished run is saved in {store}; resume with: {resume_command()}"):
        try:
            result = calibrate(config, data, fits, out, ex, overrides, store, diff_step,
                               max_evaluations, on_evaluation=checked(tell), wait=wait,
                               cost_tolerance=COST_TOLERANCE if cost_tolerance is None
                               else cost_tolerance, allow_undetermined=allow_undetermined)
        finally:  # the store is committed by then; the message follows
            ex.close()
    for line in result.lines:
        click.echo(line)
    click.echo(f"wrote {', '.join(str(f) for f in result.files)}")
    if result.undetermined and not allow_undetermined:
        click.echo(f"calibrate: {', '.join(result.undetermined)} {NOT_DETERMINED}: "
                   f"{out / CALIBRATED_NAME} not written (the report says which directions; "
                   "fit fewer keys, add measurements that move them, or give "
                   "--allow-undetermined to write it)", err=True)
        sys.exit(1)
