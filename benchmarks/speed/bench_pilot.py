"""Wall time of `pecan-study pilot` (follow-up protocol by default), warm and cold model cache.

Each run is the real command in a subprocess (imports included), into a throwaway SQLite file,
without the report. Warm: the project's cached driving data set and PECAN model
(`data/driving_dataset.npz`, `data/models/`), trained first if missing. Cold: an empty working
directory and models directory, so the data set is simulated and PECAN trained inside the run.
Prints the median of `--repeats` runs; the budget (issue 10) is 180 s for 20 follow-up
participants, warm; issue 18's is 30 s (`--budget 30`). Exit status 1 when the warm median exceeds `--budget`. On a shared machine the
figures are noisy: the load average is printed beside them.

    .venv/bin/python benchmarks/speed/bench_pilot.py [--participants 20] [--repeats 1] [--workers 1] [--cold]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# the CLI of this checkout, run by this interpreter (works from a git worktree without its own .venv)
CLI = [sys.executable, "-c", "import sys; from study.cli import main; sys.argv[0] = 'pecan-study'; main()"]


def run_once(protocol: str, participants: int, workers: int, cold: bool) -> float:
    """Wall seconds of one pilot command (RuntimeError with its stderr if it fails)."""
    with tempfile.TemporaryDirectory(prefix="bench-pilot-") as tmp:
        env = dict(os.environ)
        cwd = ROOT
        if cold:
            env["PECAN_STUDY_MODELS_DIR"] = str(Path(tmp) / "models")
            cwd = Path(tmp)
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        cmd = [*CLI, "pilot", "--protocol", protocol, "--participants", str(participants), "--seed", "0",
               "--url", f"sqlite:///{Path(tmp) / 'bench.sqlite'}", "--no-report", "--workers", str(workers),
               "--summary", str(Path(tmp) / "summary.json")]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"pilot failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
        return seconds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--protocol", default="followup")
    ap.add_argument("--participants", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--cold", action="store_true", help="also time a cold cache (data set + training)")
    ap.add_argument("--budget", type=float, default=180.0, help="seconds allowed for the warm median")
    ap.add_argument("--json", type=Path, help="append the figures to this JSON-lines file")
    args = ap.parse_args()
    # make sure the warm cache exists before timing
    subprocess.run([sys.executable, "-c", "from study.models import load_driving_resources as f; f()"],
                   cwd=ROOT, check=True, capture_output=True)
    out = {"protocol": args.protocol, "participants": args.participants, "workers": args.workers,
           "load_average": os.getloadavg()[0]}
    warm = [run_once(args.protocol, args.participants, args.workers, cold=False) for _ in range(args.repeats)]
    out["warm_median_s"] = statistics.median(warm)
    if args.cold:
        cold = [run_once(args.protocol, args.participants, args.workers, cold=True) for _ in range(args.repeats)]
        out["cold_median_s"] = statistics.median(cold)
    out["load_average_after"] = os.getloadavg()[0]
    print(f"pilot {args.protocol}, {args.participants} participants, {args.workers} worker(s): "
          f"warm median {out['warm_median_s']:.1f} s" + (f", cold median {out['cold_median_s']:.1f} s" if args.cold else "")
          + f" (load average {out['load_average']:.1f} -> {out['load_average_after']:.1f}, {os.cpu_count()} CPUs)")
    if args.json:
        with args.json.open("a", encoding="utf-8") as f:
            f.write(json.dumps(out) + "\n")
    return 0 if out["warm_median_s"] <= args.budget else 1


if __name__ == "__main__":
    sys.exit(main())
