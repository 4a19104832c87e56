"""`pecan-study data robot`: build one participant's Study 1 robot data set and write it to a file."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from study.cli.common import fail, file_errors


def robot(
    participant: str = typer.Option(..., "--participant", help="Participant code, e.g. P07."),
    out: Path = typer.Option(..., "--out", help="Output file (.npz), e.g. data/robot_P07.npz."),
    seed: Optional[int] = typer.Option(
        None, "--seed", help="Participant seed for the Pour Coffee variation (default: hashed from the code)."
    ),
    import_pour: Optional[list[Path]] = typer.Option(
        None, "--import-pour", help="A recorded Pour Coffee extreme (.csv/.npz); give it twice, once per extreme."
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing file."),
) -> None:
    """6 shared demos (handover_plate, place_cup) + the participant's 2 Pour Coffee extremes.

    Each --import-pour file is at most 16 MB and 100,000 samples (study.envs.robot_import).
    """
    from db import validation as v

    try:
        v.participant_code(participant)
    except ValueError as exc:
        fail(str(exc))
    if seed is not None and not 0 <= seed < 2**32:
        fail(f"--seed must be in 0..{2**32 - 1}, got {seed}")
    with file_errors():
        _robot(participant, out, seed, import_pour, force)


def _robot(participant: str, out: Path, seed: Optional[int], import_pour: Optional[list[Path]],
           force: bool) -> None:
    if out.exists() and out.is_dir():
        fail(f"{out} is a directory; give a file path such as {out / 'robot_dataset.npz'}")
    if out.exists() and not force:
        fail(f"{out} exists; pass --force to overwrite it")
    from study.datasets.robot import build_robot_dataset, save_robot_dataset

    try:
        ds = build_robot_dataset(participant, seed=seed, pour_files=import_pour or None)
    except ValueError as exc:
        fail(str(exc))
    try:
        path = save_robot_dataset(ds, out)
    except OSError as exc:
        fail(f"cannot write {out}: {exc}")
    typer.echo(
        f"wrote {path}: {len(ds.trajectories)} demos x {ds.trajectories.shape[1]} steps x "
        f"{ds.trajectories.shape[2]} joints, participant {ds.participant_code} (seed {ds.seed})"
    )
    for k in range(len(ds.trajectories)):
        label = {0: "closest", 1: "farthest"}.get(int(ds.labels[k]), "unlabeled")
        typer.echo(
            f"  {ds.tasks[ds.task_ids[k]]:<15} {label:<9} style {ds.styles_cm[k]:5.1f} cm  "
            f"task error {ds.task_errors_cm[k]:.2f} cm  ({ds.sources[k]})"
        )


def register(data_app: typer.Typer) -> None:
    """Add `robot` to the `data` group."""
    data_app.command("robot")(robot)
