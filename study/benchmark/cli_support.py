"""What `pecan-study benchmark` does around the runner: arguments -> config, progress bar, summary."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from study.benchmark.envs import get_env
from study.benchmark.evaluate import METRICS
from study.benchmark.runner import BenchmarkConfig, BenchmarkOutcome, JobResult, run_benchmark


def summary_table(out: Path, title: str) -> Table:
    """Rich table of mean ± SE per method and metric from a results CSV."""
    from study.benchmark.summary import load_results, mean_se, method_order

    df = load_results(out)
    stats = mean_se(df).set_index(["method", "metric"])
    table = Table(title=title)
    table.add_column("method")
    table.add_column("n", justify="right")
    for m in METRICS:
        table.add_column(m, justify="right")
    for method in method_order(df):
        n = int(stats.loc[(method, METRICS[0]), "n"]) if (method, METRICS[0]) in stats.index else 0
        cells = []
        for m in METRICS:
            if (method, m) in stats.index:
                r = stats.loc[(method, m)]
                cells.append(f"{r['mean']:.3g} ± {r['se']:.2g}")
            else:
                cells.append("-")
        table.add_row(method, str(n), *cells)
    return table


def default_out(env: str, profile: str) -> Path:
    """results/<stem>.csv for the `ours` profile, results/<profile>/<stem>.csv for another (a
    folder of its own, so the sweep files beside it keep their `<stem>_style_dims.csv` names and
    the report's reader of results/*.csv meets one profile). The stem is the env's name with "_"
    for "-" (robot_arm, polynomial_4), as the committed files and the claims' reader name them."""
    stem = env.replace("-", "_")
    return Path("results") / (f"{stem}.csv" if profile == "ours" else f"{profile}/{stem}.csv")


def run_from_cli(
    env: str,
    methods: tuple[str, ...],
    runs: int,
    jobs: int,
    out: Path | None,
    seed: int,
    force: bool,
    style_dims: tuple[int, ...] | None,
    n_demos: tuple[int, ...] | None,
    max_steps: int | None,
    data: Path | None,
    console: Console | None = None,
    scheduler: str | None = None,
    profile: str = "ours",
) -> int:
    """Run the benchmark with a progress bar and print the summary; return the exit code."""
    console = console or Console(stderr=True)
    provider = get_env(env)
    if data is not None:
        if not Path(data).is_file():
            raise ValueError(f"data-set file {data} does not exist")
        provider = dataclasses.replace(provider, path=str(data))
    out = Path(out) if out is not None else default_out(env, profile)
    cfg = BenchmarkConfig(env, methods, runs, seed, style_dims, n_demos, max_steps, profile)
    cfg.validate()
    if out.exists() and not force:
        from study.benchmark.runner import check_resumable

        check_resumable(out, cfg)  # refuses a file made with other arguments
        console.print(f"resuming {out}: finished runs are kept")
    if scheduler is not None and scheduler != "local" and jobs != 1:
        console.print(f"--jobs {jobs} is not used with --scheduler {scheduler}: the cluster's workers set the parallelism")
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console) as bar:
        task = bar.add_task(f"benchmark {env} (profile {profile})", total=None)

        def on_result(res: JobResult, done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)
            if res.error:
                first = res.error.splitlines()[0]
                bar.console.print(f"[red]FAILED[/red] {res.job.method} run {res.job.run} (seed {res.job.seed}): {first}")

        outcome: BenchmarkOutcome = run_benchmark(cfg, provider, out, jobs=jobs, force=force, on_result=on_result,
                                                 scheduler=scheduler)
    console.print(f"{len(outcome.results)} models trained ({outcome.skipped} already done) in "
                  f"{outcome.wall_seconds:.1f} s -> {out}")
    if out.exists():
        Console().print(summary_table(out, f"{env}, profile {profile}: mean ± SE over runs"))
    if outcome.failures:
        seeds = ", ".join(f"{r.job.method}/seed {r.job.seed}" for r in outcome.failures)
        console.print(f"[red]{len(outcome.failures)} run(s) failed[/red] ({seeds}); details in "
                      f"{out.with_suffix('.json')}; rerun the same command to retry them")
        return 1
    return 0
