"""Every committed benchmark result, whether today's code made it, and one command that rebuilds them.

    python -m study.benchmark.rebuild status  [--results results]
    python -m study.benchmark.rebuild rebuild [--results results] [--jobs 2] [--only GLOB] [--stale-only]
    make results          # rebuild --jobs 2, then the claims tables (results/claims/)

A result file is a CSV under `--results` (any depth) with a JSON sidecar whose `config` holds the
benchmark's arguments (env, methods, runs, base seed, sweeps, profile). It is *fresh* when its
sidecar's code fingerprint is today's (`store.code_fingerprint`: the sources that compute rows),
*stale* otherwise. `rebuild` reruns each file's own arguments from scratch, so no list of commands
can drift from the files; each file is then stamped with the commit, the CPU model and the BLAS
kernel choice that made it (`store.versions`).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from study.benchmark import store

SKIPPED_DIRS = ("claims", "pilot")  # tables generated from results, and the pilots' own JSON files


@dataclass(frozen=True)
class ResultFile:
    """One committed benchmark result: its CSV and what its sidecar says made it."""

    csv: Path
    config: dict[str, Any]
    versions: dict[str, Any]

    @property
    def fingerprint(self) -> str:
        return str(self.versions.get("code_fingerprint", ""))

    @property
    def commit(self) -> str:
        return str(self.versions.get("git_commit", "unknown"))[:7]

    @property
    def cpu(self) -> str:
        """The CPU model that made the file ("" for files written before sidecars recorded it)."""
        return str(self.versions.get("cpu", ""))

    def is_fresh(self, fingerprint: str) -> bool:
        return bool(self.fingerprint) and self.fingerprint == fingerprint

    def benchmark_config(self) -> Any:
        """The `BenchmarkConfig` that reproduces the file."""
        from study.benchmark.runner import BenchmarkConfig

        c = self.config

        def ints(key: str) -> tuple[int, ...] | None:
            return None if c.get(key) is None else tuple(int(v) for v in c[key])

        return BenchmarkConfig(
            env=c["env"], methods=tuple(c["methods"]), runs=int(c["runs"]), base_seed=int(c.get("base_seed", 0)),
            style_dims=ints("style_dims"), n_demos=ints("n_demos"), max_steps=c.get("max_steps"),
            profile=c.get("profile", store.DEFAULT_PROFILE),
        )


def result_files(root: Path) -> list[ResultFile]:
    """Every benchmark result under `root` (sorted by path); ValueError if `root` is not a folder."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"results folder {root} does not exist")
    found = []
    for path in sorted(root.rglob("*.csv")):
        if any(part in SKIPPED_DIRS for part in path.relative_to(root).parts[:-1]):
            continue
        side = store.sidecar_path(path)
        if not side.is_file():
            continue
        try:
            data = json.loads(side.read_text())
        except ValueError as exc:
            raise ValueError(f"{side} is not valid JSON ({exc}); fix or delete it") from None
        config = data.get("config")
        if isinstance(config, dict) and "env" in config and "methods" in config:
            found.append(ResultFile(path, config, data.get("versions") or {}))
    return found


def status_lines(files: list[ResultFile], root: Path, fingerprint: str | None = None) -> list[str]:
    """One line per file: fresh or stale, the commit and CPU that made it."""
    fingerprint = fingerprint or store.code_fingerprint()
    lines = []
    for f in files:
        state = "fresh" if f.is_fresh(fingerprint) else "STALE"
        lines.append(f"{state:5}  {f.csv.relative_to(root)}  commit {f.commit}, CPU {f.cpu or 'not recorded'}")
    return lines


def rebuild(files: list[ResultFile], jobs: int = 1, echo: Any = print,
            envs: dict[str, Any] | None = None) -> list[str]:
    """Rerun every file's benchmark from scratch with its own arguments (`envs`: name -> provider,
    default `available_envs()`); the failed runs' descriptions (file: method/seed)."""
    from study.benchmark.envs import available_envs
    from study.benchmark.runner import run_benchmark

    envs = available_envs() if envs is None else envs
    failed = []
    for i, f in enumerate(files, 1):
        cfg = f.benchmark_config()
        if cfg.env not in envs:
            raise ValueError(f"{f.csv}: env {cfg.env!r} is not available here ({', '.join(envs)})")
        started = time.perf_counter()
        echo(f"[{i}/{len(files)}] {f.csv}: {cfg.env}, {', '.join(cfg.methods)}, {cfg.runs} runs, profile {cfg.profile}")
        outcome = run_benchmark(cfg, envs[cfg.env], f.csv, jobs=jobs, force=True)
        failed += [f"{f.csv}: {r.job.method}/seed {r.job.seed}" for r in outcome.failures]
        echo(f"    {len(outcome.results)} models in {time.perf_counter() - started:.0f} s")
    return failed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", choices=("status", "rebuild"))
    parser.add_argument("--results", default="results", help="the folder of committed results")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes per benchmark")
    parser.add_argument("--only", default=None, help="rebuild only files whose path matches this glob")
    parser.add_argument("--stale-only", action="store_true", help="rebuild only the stale files")
    args = parser.parse_args(argv)
    root = Path(args.results)
    try:
        files = result_files(root)
    except ValueError as exc:
        parser.error(str(exc))
    fingerprint = store.code_fingerprint()
    if args.command == "status":
        lines = status_lines(files, root, fingerprint)
        print("\n".join(lines))
        stale = sum(line.startswith("STALE") for line in lines)
        print(f"{len(files)} result files, {stale} stale" + (" (`make results` rebuilds them)" if stale else ""))
        return 1 if stale else 0
    chosen = [f for f in files if (args.only is None or fnmatch.fnmatch(str(f.csv), args.only))
              and not (args.stale_only and f.is_fresh(fingerprint))]
    failed = rebuild(chosen, args.jobs)
    from study.benchmark.claims import write_tables

    for name in write_tables(root, root / "claims"):
        print(f"wrote {root / 'claims' / name}")
    if failed:
        print(f"{len(failed)} run(s) failed:\n  " + "\n  ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
