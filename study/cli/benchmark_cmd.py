"""`pecan-study benchmark`: the simulation benchmark of PECAN against its ablations and baselines."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from study.benchmark.defaults import DEFAULT_COMPARISON
from study.cli.common import fail, stdout_to_stderr

PROFILE_METHODS = {profile: ",".join(names) for profile, names in DEFAULT_COMPARISON.items()}
DEFAULT_METHODS = PROFILE_METHODS["ours"]
MAX_RUNS = 10_000  # training runs per method (the paper: 20); a typo must not start years of work
MAX_JOBS = 256


def _int_list(text: Optional[str], name: str) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        fail(f"{name} must be comma-separated integers; got {text!r}")
    if not values:
        fail(f"{name} is empty")
    return values


def benchmark(
    env: Optional[str] = typer.Option(
        None, help="(default driving) ""Environment: driving, platforms, polynomial-4, polynomial-5, polynomial-6, robot-arm, or the "
                    "held-out planar-reach family reach-3 / reach-2 (docs/heldout.md)."
    ),
    methods: Optional[str] = typer.Option(
        None, help=f"Comma-separated method names (default: the profile's; ours: {DEFAULT_METHODS})."),
    profile: str = typer.Option(
        "ours", help="Settings the methods train with: 'ours' (today's methods, baselines given PECAN's generic "
                     "restart help) or 'paper' (each method as its paper / reference code trains it; "
                     "default output results/paper/<env>.csv). See docs/benchmark.md."),
    runs: int = typer.Option(20, min=1, help="Training runs per method; run r uses seed SEED + r (--heldout: "
                                             "seeds 100, 101, ...)."),
    jobs: int = typer.Option(1, min=1, help="Parallel worker processes (one torch thread each)."),
    out: Optional[Path] = typer.Option(
        None, help="Results CSV (default results/<env>.csv, results/paper/<env>.csv for --profile paper); "
                   "sidecar <out>.json. With --heldout: the folder of the held-out files (default results/heldout)."),
    seed: int = typer.Option(0, min=0, help="Base seed."),
    force: bool = typer.Option(False, "--force", help="Delete an existing results file and start over."),
    style_dims: Optional[str] = typer.Option(None, help="Sweep the canonical-space dimension, e.g. 1,2,3."),
    n_demos: Optional[str] = typer.Option(None, help="Sweep the training-set size (8 extremes + random), e.g. 16,32,48,64."),
    max_steps: Optional[int] = typer.Option(None, min=1, help="Cap optimiser steps per model (smoke tests only)."),
    data: Optional[Path] = typer.Option(None, help="Data-set file (default: the environment's cached file)."),
    scheduler: Optional[str] = typer.Option(
        None, help="Run the jobs on Dask: 'local' (a LocalCluster of --jobs worker processes) or a "
                   "scheduler address tcp://HOST:PORT (its workers set the parallelism). Default: "
                   "this process (--jobs 1) or a pool of --jobs processes."),
    heldout: bool = typer.Option(
        False, "--heldout", help="The held-out table of docs/heldout.md: every held-out set (seeds 100..) x the "
                                 "default methods and the paper preset ('paper:pecan'), trained where missing "
                                 "into <out>/<set>.csv and <out>/paper/<set>.csv, printed beside the floors with "
                                 "issue 32's goals."),
    sets: Optional[str] = typer.Option(None, help="With --heldout: comma-separated held-out sets (default all)."),
    no_train: bool = typer.Option(False, "--no-train", help="With --heldout: print the table from the files as "
                                                            "they are, training nothing."),
    markdown: bool = typer.Option(False, "--markdown", help="With --heldout: print the table as markdown."),
    preset_dir: Optional[Path] = typer.Option(
        None, "--preset-dir", help="With --heldout: the folder of the paper preset's files "
                                   "(<preset-dir>/<set>.csv; default <out>/paper), e.g. a new default's rows "
                                   "in their own --out beside the preset's files in results/heldout/paper."),
) -> None:
    """Train every method RUNS times, score each on the full trajectory set, append to a CSV.

    The same command again resumes; other arguments on an existing file need --force.
    """
    from study.benchmark.cli_support import run_from_cli

    if heldout:
        _heldout(runs, jobs, out, methods, sets, max_steps, force, no_train, markdown, preset_dir,
                 {"--env": env, "--style-dims": style_dims, "--n-demos": n_demos, "--data": data,
                  "--scheduler": scheduler, "--seed": seed or None, "--profile": None if profile == "ours" else profile})
        return
    unused = [o for o, v in (("--sets", sets), ("--no-train", no_train), ("--markdown", markdown),
                             ("--preset-dir", preset_dir)) if v]
    if unused:
        fail(f"{', '.join(unused)} only apply with --heldout")
    env = env or "driving"
    if runs > MAX_RUNS:
        fail(f"--runs must be <= {MAX_RUNS}, got {runs}")
    if jobs > MAX_JOBS:
        fail(f"--jobs must be <= {MAX_JOBS}, got {jobs}")
    if profile not in PROFILE_METHODS:
        fail(f"--profile must be one of {', '.join(PROFILE_METHODS)}; got {profile!r}")
    method_names = tuple(m.strip() for m in (methods or PROFILE_METHODS[profile]).split(",") if m.strip())
    if scheduler is not None:
        from study.benchmark.dask_backend import check_address

        try:
            scheduler = check_address(scheduler)
        except ValueError as exc:
            fail(str(exc))
    try:
        code = run_from_cli(
            env=env, methods=method_names, runs=runs, jobs=jobs, out=out, seed=seed, force=force,
            style_dims=_int_list(style_dims, "--style-dims"), n_demos=_int_list(n_demos, "--n-demos"),
            max_steps=max_steps, data=data, scheduler=scheduler, profile=profile,
        )
    except (ValueError, ConnectionError) as exc:
        fail(str(exc))
    if code:
        raise typer.Exit(code)


def _heldout(runs: int, jobs: int, out: Optional[Path], methods: Optional[str], sets: Optional[str],
             max_steps: Optional[int], force: bool, no_train: bool, as_markdown: bool,
             preset_dir: Optional[Path], refused: dict[str, object]) -> None:
    """`benchmark --heldout`: train what is missing (unless --no-train), then print the table."""
    from rich.console import Console

    from study.benchmark import heldout as ho

    given = [name for name, value in refused.items() if value is not None]
    if given:
        fail(f"{', '.join(given)} do not apply with --heldout (its sets fix env, seeds and profiles; "
             "docs/heldout.md)")
    if runs > MAX_RUNS or jobs > MAX_JOBS:
        fail(f"--runs must be <= {MAX_RUNS} and --jobs <= {MAX_JOBS}")
    try:
        names = ho.parse_sets(sets)
        method_names = tuple(m.strip() for m in methods.split(",") if m.strip()) if methods else ho.DEFAULT_METHODS
        ho.split_methods(method_names)
        folder = Path(out) if out is not None else ho.DEFAULT_DIR
        console = Console(stderr=True)
        failures = []
        def progress(name: str, res, done: int, total: int) -> None:
            state = "[red]FAILED[/red] " if res.error else ""
            console.print(f"{state}{name}: {res.job.profile}/{res.job.method} seed {res.job.seed} ({done}/{total})")

        # stdout holds only the table: what the envs' libraries print on import (pybullet's
        # build-time banner, from C) goes to stderr with the progress
        with stdout_to_stderr():
            if not no_train:
                failures = ho.run_heldout(names, method_names, runs, folder, jobs, max_steps, force, progress,
                                          preset_dir=preset_dir)
            frame = ho.heldout_frame(names, runs, folder, method_names, preset_dir=preset_dir)
    except (ValueError, ConnectionError) as exc:
        fail(str(exc))
    if as_markdown:
        typer.echo(ho.markdown(frame))
    else:
        Console(width=220).print(ho.rich_table(frame, ho.title(names, runs)))
    if failures:
        console.print(f"[red]{len(failures)} run(s) failed[/red]; rerun the same command to retry them")
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add `benchmark` to the main app."""
    app.command("benchmark")(benchmark)
