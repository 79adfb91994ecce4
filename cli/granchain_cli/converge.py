"""granchain converge CONFIG: the speed/accuracy ladder for each scene (or one)."""

from __future__ import annotations

from pathlib import Path

import click

from granchain_cli.options import OneLineCommand, echo_config_warnings, one_line, set_option


@click.command("converge", cls=OneLineCommand)
@click.argument("config", type=click.Path(path_type=str))
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Folder for the CSV and PNG (default: reports/<name>/converge/).")
@click.option("--only", "only", multiple=True, metavar="RUN_ID|INDEX",
              help="Only this scene (run id, or its index in the run matrix). Repeatable.")
@click.option("--axes", default="dt,ti,rtol,slow,mesh,model,perturb", show_default=True,
              help="Comma-separated ladder axes (ti: Takahashi-Imada, chain1d only; perturb: "
                   "the sensitivity floor).")
@click.option("--rtols", default=None, metavar="R1,R2,...",
              help="DOPRI5 tolerances of the rtol axis (default 1e-5 ... 1e-11); the "
                   "tightest is the reference of the time axes.")
@set_option
def command(config, out_dir, only, axes, rtols, overrides) -> None:
    """Run a ladder of settings per scene and measure cost against error."""
    from granchain import output_files
    from granchain.config import ConfigError, load_config
    from granchain.converge import AXES, RTOLS, check_axes

    cfg = load_config(config, overrides)
    echo_config_warnings(cfg.warnings)
    scenes = list(cfg.scenes)
    if only:
        picked = []
        for key in only:
            match = [s for s in scenes if s.run_id == key]
            if not match and key.isdigit() and int(key) < len(scenes):
                match = [scenes[int(key)]]
            if not match:
                raise ConfigError(f"--only: expected a run id or an index below {len(scenes)}, "
                                  f"got {key!r}")
            ids = {p.run_id for p in picked}  # a scene named twice runs once
            picked.extend(m for m in match if m.run_id not in ids)
        scenes = picked
    wanted = tuple(a.strip() for a in axes.split(",") if a.strip())
    bad = [a for a in wanted if a not in AXES] or ([] if wanted else [axes])
    if bad:
        raise ConfigError(f"--axes: expected names from {', '.join(AXES)}, got {bad[0]!r}")
    tolerances = RTOLS
    if rtols:
        try:
            tolerances = tuple(float(r) for r in rtols.split(",") if r.strip())
        except ValueError:
            tolerances = ()
        if not tolerances or min(tolerances) <= 0 or max(tolerances) >= 1:
            raise ConfigError(f"--rtols: expected relative tolerances in (0, 1) separated by "
                              f"commas, got {rtols!r}")
    kept = check_axes(scenes, wanted, tolerances)  # before the folder: nothing to run
    kept_ids = {s.run_id for s in kept}
    for scene in scenes:
        if scene.run_id not in kept_ids:
            click.echo(f"[offset {scene.offset * 1e3:.1f} mm, M {scene.striker.mass * 1e3:.1f} "
                       f"g] skipped: no rung of --axes {','.join(wanted)} on its level",
                       err=True)
    scenes = kept
    with output_files.folder(out_dir or Path("reports") / cfg.name / "converge") as out:
        _ladders(cfg, scenes, wanted, tolerances, out)


def _ladders(cfg, scenes, wanted, tolerances, out: Path) -> None:
    """Each scene's ladder, its figure as soon as it is done, then the table of them all."""
    import pandas as pd

    from granchain import output_files
    from granchain.converge import plot_ladder, run_ladder

    tables = []
    for scene in scenes:
        tag = f"offset {scene.offset * 1e3:.1f} mm, M {scene.striker.mass * 1e3:.1f} g"

        def progress(rung, res, i, n, tag=tag):
            click.echo(f"[{tag}] {i}/{n} {rung.label}: {res.status} {res.wall_time:.3f} s",
                       err=True)
            if res.error:  # on a line of its own, like a sweep's failed run
                click.echo(f"  error: {one_line(res.error)}", err=True)

        table = run_ladder(scene, wanted, progress, tolerances)
        table.insert(0, "run_id", scene.run_id)
        table.insert(1, "offset_mm", scene.offset * 1e3)
        table.insert(2, "striker_mass_g", scene.striker.mass * 1e3)
        png = out / f"converge_{scene.run_id}.png"
        plot_ladder(table, f"{cfg.name}: {tag}", png)
        tables.append(table)
        click.echo(f"{tag}: {png}")
    csv = out / "converge.csv"
    with output_files.replaced(csv) as tmp:  # whole or not at all
        pd.concat(tables).to_csv(tmp, index=False)
    click.echo(f"table: {csv}")
