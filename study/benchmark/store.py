"""The results file of a benchmark: a long-format CSV appended run by run, and its JSON sidecar.

CSV columns: env, profile, method, run, seed, [style_dim,] [n_demos,] metric, value — the sweep
columns only when that sweep is on; `profile` is the benchmark profile ("ours" or "paper",
docs/benchmark.md) the rows were trained under. One row per (run, metric); a run's rows are
written together and flushed, so a crash loses at most the run in progress. The sidecar
`<out>.json` holds the arguments that identify the benchmark (a rerun with other arguments,
another profile included, is refused), library versions, per-run timings and failures.

Older files: written before the profile column (every one of them under today's `ours` methods)
and before the metric names changed. Until then `monotonicity` was the min-max scaled variant and
`monotonicity_raw` the paper's; now `monotonicity` is the paper's (raw ‖Δθ‖) and
`monotonicity_scaled` ours. `read_rows` and `upgrade_rows` give old files the new names and the
profile "ours", so readers see one vocabulary.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any, Iterable

from atomic_files import write_text_atomic

BASE_COLUMNS = ("env", "profile", "method", "run", "seed")
DEFAULT_PROFILE = "ours"  # what a file without the profile column was trained under
# old metric name -> new one, for files written before the rename (`is_old_naming`)
OLD_METRIC_NAMES = {"monotonicity": "monotonicity_scaled", "monotonicity_raw": "monotonicity"}
TAIL_COLUMNS = ("metric", "value")


def columns(sweep_columns: Iterable[str]) -> list[str]:
    """Header of a results CSV with the given sweep columns."""
    return [*BASE_COLUMNS, *sweep_columns, *TAIL_COLUMNS]


def sidecar_path(out: Path) -> Path:
    """`results/driving.csv` -> `results/driving.json`."""
    return out.with_suffix(".json")


def read_rows(out: Path) -> list[dict[str, str]]:
    """Rows of an existing results CSV (as strings), in today's vocabulary (`upgrade_rows`)."""
    with out.open(newline="") as fh:
        return upgrade_rows(list(csv.DictReader(fh)))


def is_old_naming(metrics: Iterable[str]) -> bool:
    """Whether a file's metric names are those of before the rename: it has `monotonicity` but no
    `monotonicity_scaled` (files from before commit f5de189 have no `monotonicity_raw` either; their
    `monotonicity` is still the scaled one). The rule of `analysis.benchmark.normalise_metric_names`."""
    names = set(metrics)
    return "monotonicity" in names and "monotonicity_scaled" not in names


def upgrade_rows(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """Rows of one file with the profile filled in ("ours" where the file has no profile column)
    and old metric names renamed (module docstring); rows already new are returned as they are."""
    old = is_old_naming(r.get("metric", "") for r in rows)
    for r in rows:
        if not r.get("profile"):
            r["profile"] = DEFAULT_PROFILE
        if old:
            r["metric"] = OLD_METRIC_NAMES.get(r["metric"], r["metric"])
    return rows


def upgrade_frame(df: "Any") -> "Any":
    """`upgrade_rows` for a pandas DataFrame of one results file (a copy)."""
    df = df.copy()
    if "profile" not in df.columns:
        df.insert(1 if "env" in df.columns else 0, "profile", DEFAULT_PROFILE)
    df["profile"] = df["profile"].fillna(DEFAULT_PROFILE)
    if "metric" in df.columns:
        from analysis.benchmark import normalise_metric_names

        df, _ = normalise_metric_names(df)
    return df


def read_header(out: Path) -> list[str]:
    with out.open(newline="") as fh:
        return next(csv.reader(fh), [])


def append_rows(out: Path, header: list[str], rows: list[dict[str, Any]]) -> None:
    """Append rows (writing the header first if the file is new) and flush them to disk."""
    new = not out.exists() or out.stat().st_size == 0
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=header, lineterminator="\n")
        if new:
            writer.writeheader()
        writer.writerows(rows)
        fh.flush()
        os.fsync(fh.fileno())


def read_sidecar(out: Path) -> dict[str, Any] | None:
    path = sidecar_path(out)
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"sidecar {path} is not valid JSON ({exc}); use --force to start over") from exc


def write_sidecar(out: Path, data: dict[str, Any]) -> None:
    """Write the sidecar atomically."""
    # (the folder is created: --out may name one that does not exist yet)
    write_text_atomic(sidecar_path(out), json.dumps(data, indent=2, sort_keys=True) + "\n", fsync=False)


# The sources whose change can change a benchmark number: the methods, the data sets and
# environments they are trained on, and the benchmark itself.
FINGERPRINT_PACKAGES = ("pecan", "study/benchmark", "study/datasets", "study/envs")
# Modules of those packages that read, judge, schedule or rebuild result files but never compute a
# row (the Dask and pool backends give the same rows: tests/study/test_benchmark_dask.py): a change
# to them leaves every committed result fresh.
FINGERPRINT_EXCLUDED = frozenset({
    "study/benchmark/claims.py", "study/benchmark/summary.py", "study/benchmark/cli_support.py",
    "study/benchmark/dask_backend.py", "study/benchmark/rebuild.py", "study/benchmark/heldout.py",
    "study/benchmark/defaults.py",
})


def code_fingerprint(root: Path | None = None) -> str:
    """SHA-256 over the Python sources of FINGERPRINT_PACKAGES but FINGERPRINT_EXCLUDED (paths and
    contents, sorted), so a results file is never resumed by code that would compute other
    numbers. Documentation, the app, the tests and the readers of result files do not enter it."""
    import hashlib

    root = root or Path(__file__).resolve().parents[2]
    digest = hashlib.sha256()
    for package in FINGERPRINT_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            if path.relative_to(root).as_posix() in FINGERPRINT_EXCLUDED:
                continue
            digest.update(str(path.relative_to(root)).encode())
            digest.update(b"\0")
            digest.update(path.read_bytes())
    return digest.hexdigest()


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo on Linux; `platform.processor()` elsewhere): float
    results may differ in the last bits between CPU models, so a result file records it."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def versions() -> dict[str, str]:
    """Python, platform, CPU model and BLAS kernel choice, key libraries and the git commit of the
    tree, for the sidecar."""
    import numpy
    import scipy
    import torch

    info = {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE", ""),
        "torch_cpu_capability": str(torch.backends.cpu.get_cpu_capability()),
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "code_path": str(Path(__file__).resolve().parents[2]),  # the tree the code was imported from
        "code_fingerprint": code_fingerprint(),
    }
    try:
        info["git_commit"] = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        info["git_commit"] = "unknown"
    return info
