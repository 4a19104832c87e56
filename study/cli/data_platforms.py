"""`pecan-study data platforms`: generate (or reuse) the 60-demo robot-platforms data set."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from study.cli.common import fail, file_errors


def platforms(
    out: Path = typer.Option(..., "--out", help="Output file (.npz), e.g. data/platforms_dataset.npz."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seeds the 12 random styles and every demo's box start."),
    force: bool = typer.Option(False, "--force", help="Rebuild even if OUT is an up-to-date cache."),
) -> None:
    """60 scripted, verified robosuite demos (Kuka, Panda, UR5 x 20 styles), cached in OUT.

    OUT is reused when it was made with the same seed by the current generator version; otherwise
    (or with --force) it is rebuilt. Failed demos are retried with a new seed and listed.
    """
    with file_errors():
        _platforms(out, seed, force)


def _platforms(out: Path, seed: int, force: bool) -> None:
    if out.exists() and out.is_dir():
        fail(f"{out} is a directory; give a file path such as {out / 'platforms_dataset.npz'}")
    from tqdm import tqdm

    from study.datasets import platforms as pds
    from study.datasets.npzfile import read_cache

    if not force:
        ds, why = read_cache(out, pds.load_platforms_dataset, seed, pds.GENERATOR_VERSION)
        if ds is not None:
            typer.echo(f"{out} is up to date (generator {ds.generator_version}, seed {seed}); "
                       "nothing to do (--force rebuilds it)")
            return
        if why:
            typer.echo(f"{why}; rebuilding")
    with tqdm(total=None, desc="platforms demos", unit="demo") as bar:
        def progress(done: int, total: int, note: str) -> None:
            bar.total = total
            bar.set_postfix_str(note)
            bar.update(done - bar.n)

        try:
            ds = pds.build_platforms_dataset(seed=seed, progress=progress)
        except RuntimeError as exc:
            fail(str(exc))
    try:
        path = pds.save_platforms_dataset(ds, out)
    except OSError as exc:
        fail(f"cannot write {out}: {exc}")
    err = np.abs(ds.measured - ds.styles).max(axis=0)
    typer.echo(f"wrote {path}: {len(ds)} demos x {ds.trajectories.shape[1]} states x 13; "
               f"max |measured - commanded| = {err[0]:.2f} deg, {err[1] * 100:.2f} cm, {err[2] * 100:.2f} cm")
    typer.echo(f"{len(ds.retries)} failed attempt(s) retried with a new seed" + (":" if ds.retries else ""))
    for line in ds.retries:
        typer.echo(f"  {line}")


def register(data_app: typer.Typer) -> None:
    """Add `platforms` to the `data` group."""
    data_app.command("platforms")(platforms)
