"""`pecan-study data driving`: build the 352-trajectory driving data set and write it to a file."""

from __future__ import annotations

from pathlib import Path

import typer

from study.cli.common import fail, file_errors


def driving(
    out: Path = typer.Option(..., "--out", help="Output file (.npz), e.g. data/driving_dataset.npz."),
    seed: int = typer.Option(0, "--seed", help="Recorded in the file; the scripted scenarios do not vary with it."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing file."),
) -> None:
    """Generate the driving data set (176 styles x 2 tasks), measure every style and save it."""
    with file_errors():
        _driving(out, seed, force)


def _driving(out: Path, seed: int, force: bool) -> None:
    if out.exists() and not force:
        fail(f"{out} exists; pass --force to overwrite it")
    if out.exists() and out.is_dir():
        fail(f"{out} is a directory; give a file path such as {out / 'driving_dataset.npz'}")
    from rich.progress import Progress

    from study.datasets.driving import build_driving_dataset, save_driving_dataset

    with Progress(transient=True) as bar:
        job = bar.add_task("driving trajectories", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(job, completed=done, total=total)

        ds = build_driving_dataset(seed=seed, progress=progress)
    try:
        path = save_driving_dataset(ds, out)
    except OSError as exc:
        fail(f"cannot write {out}: {exc}")
    err = abs(ds.measured - ds.commanded).max(axis=0)
    typer.echo(
        f"wrote {path}: {len(ds)} trajectories x {ds.states.shape[1]} steps (dt {ds.dt:g} s); "
        f"max |measured - commanded| = {err[0]:.3f} km/h, {err[1]:.3f} ft"
    )


def register(data_app: typer.Typer) -> None:
    """Add `driving` to the `data` group."""
    data_app.command("driving")(driving)
