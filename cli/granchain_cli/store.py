"""granchain store check STORE [--salvage NEW]: what in a store is readable; save it.
granchain store pack STORE OUT.h5: the store as one self-contained file, to share or archive."""

from __future__ import annotations

import sys

import click

from granchain_cli.options import OneLineGroup, StoreFile, store_argument


@click.group("store", cls=OneLineGroup)
def command() -> None:
    """Inspect and repair result stores."""


@command.command("check")
@store_argument
@click.option("--salvage", "new", type=StoreFile(), default=None,
              metavar="NEW", help="Copy every intact run into the new store NEW.")
@click.option("--errors/--no-errors", default=True, show_default=True,
              help="List the error of each failed run.")
def check(store, new, errors) -> None:
    """Report the runs of STORE that read in full (exit 1 if anything is damaged)."""
    from granchain.store import check_store, salvage

    rep = check_store(store)
    if rep.layout_error:
        click.echo(rep.layout_error)
    elif rep.file_error:
        click.echo(f"{store}: the HDF5 file cannot be opened: {rep.file_error}")
    for line in rep.problems:
        click.echo(f"{store}: {line}")
    n_runs = len(rep.ok) + len(rep.failed)
    click.echo(f"{store}: {n_runs} readable run(s): {len(rep.ok)} ok, {len(rep.failed)} failed; "
               f"{len(rep.damaged)} damaged; {len(rep.journal)} not yet committed (journal)")
    if rep.copies:
        click.echo(f"{store}: {len(rep.copies)} run(s) with a copy of their values in /summary "
                   "or /records that does not match its digest (listed below as 'copy')")
    if rep.unverified:
        click.echo(f"{store}: {len(rep.unverified)} readable run(s) unverified: stored before "
                   "digests and checksums, so their values cannot be checked")
    if errors:
        for rid, err in sorted(rep.failed.items()):
            click.echo(f"  failed  {rid}  {err}")
    for rid, err in sorted(rep.damaged.items()):
        click.echo(f"  damaged {rid}  {err}")
    for rid, err in sorted(rep.copies.items()):
        click.echo(f"  copy    {rid}  {err}")
    if new is not None:
        n = salvage(store, new)
        click.echo(f"{new}: {n} intact run(s) salvaged")
    elif rep.interrupted and rep.intact:
        click.echo(f"{store}: an interrupted sweep: run the same command again to resume")
    elif not rep.intact:
        click.echo(f"save the intact runs with: granchain store check {store} --salvage NEW.h5")
    if not rep.intact:
        sys.exit(1)


@command.command("pack")
@store_argument
@click.argument("out", type=StoreFile())
@click.option("--partial", is_flag=True,
              help="Exit 0 when damaged runs were left out (they are still named).")
def pack(store, out, partial) -> None:
    """Write STORE as one self-contained HDF5 file OUT (every run in it, no link to STORE's
    shards): what to mail or archive. A snapshot of the runs STORE holds now, also while a
    sweep writes it. OUT reads with every command and with plain h5py; a sweep into OUT
    resumes it (and turns it back into an index and shards: pack again to share).
    Damaged runs are left out and named (exit 1 unless --partial)."""
    from collections import Counter

    from granchain.store import _warn, pack

    done = pack(store, out)
    for line in done.problems:
        _warn(store, line)
    statuses = Counter(done.runs.values())
    click.echo(f"{out}: {len(done.runs)} run(s) packed from {store} ({statuses['ok']} ok, "
               f"{len(done.runs) - statuses['ok']} failed); one self-contained file")
    if done.left_out and not partial:
        sys.exit(1)
