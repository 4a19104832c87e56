"""Console "Prepare models" times from a cold model store (issue 35 item 4, issue 33 item 7).

    python benchmarks/speed/bench_prepare.py [--domain driving|robot|both] [--repeats 1]

Each repeat trains in a fresh, empty `PECAN_STUDY_MODELS_DIR` (a temporary folder), exactly what
the console's button runs (`study.models.ensure_driving_model`, `prepare_robot_models` for one
participant code), in this process with the machine's cores. The data sets (driving
trajectories, robot demonstrations) are the cached ones of this checkout, built first if missing:
that first build is reported on its own line. Prints seconds per repeat and the median, and
the decoded quality each prepared model records (what the console shows, with its warnings).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time


def _sidecar(path) -> dict:
    """A prepared model's sidecar (the driving checkpoint's .json, or a robot participant's meta.json)."""
    import json
    from pathlib import Path

    path = Path(path)
    return json.loads((path if path.suffix == ".json" else path.with_suffix(".json")).read_text())


def _timed(fn, *args, **kwargs) -> float:
    started = time.perf_counter()
    fn(*args, **kwargs)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domain", choices=("driving", "robot", "both"), default="both")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    domains = ("driving", "robot") if args.domain == "both" else (args.domain,)
    print(f"cores: {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}")
    for domain in domains:
        seconds = []
        for i in range(args.repeats):
            with tempfile.TemporaryDirectory() as store:
                os.environ["PECAN_STUDY_MODELS_DIR"] = store
                import study.models as models

                models.clear_cache()
                if domain == "driving":
                    seconds.append(_timed(models.ensure_driving_model, force=True))
                    quality = {"pecan": _sidecar(models.driving_model_path())["decoded_quality"]}
                else:
                    seconds.append(_timed(models.prepare_robot_models, f"BENCH{i}"))
                    quality = _sidecar(models.robot_model_dir(f"BENCH{i}") / "meta.json")["decoded_quality"]
            print(f"{domain}: repeat {i + 1}: {seconds[-1]:.1f} s (cold model store)")
            for method, q in quality.items():  # what the console then shows (no model is chosen on it)
                print(f"  {method}: agreement {q['agreement']:.2f}, out of range {q['out_of_range']:.2f}, "
                      f"warnings: {'; '.join(q['warnings']) or 'none'}")
        print(f"{domain}: median {statistics.median(seconds):.1f} s over {len(seconds)} "
              f"(goal: driving <= 30 s, robot <= 60 s on 2 idle cores)")


if __name__ == "__main__":
    main()
