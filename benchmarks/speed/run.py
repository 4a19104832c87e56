"""Run the speed benchmarks of this folder, one after another (`make bench` runs them all).

    .venv/bin/python benchmarks/speed/run.py                  # every bench_*.py, with its defaults
    .venv/bin/python benchmarks/speed/run.py --list           # their names and what each measures
    .venv/bin/python benchmarks/speed/run.py db report        # some, by name (bench_db.py, bench_report.py)
    .venv/bin/python benchmarks/speed/run.py db -- --runs 3   # one, with its own arguments after `--`

Each benchmark runs as its own process (`python benchmarks/speed/bench_<name>.py`, from the
repository's root, with this interpreter and environment) and prints its own medians; the run
stops at the first benchmark that fails and exits with its status. Several need the models or data
sets of this checkout, Chromium or PostgreSQL (see each file's docstring).
"""

from __future__ import annotations

import argparse
import ast
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def benchmarks() -> dict[str, Path]:
    """name -> file of every speed benchmark here (`bench_db.py` is named `db`), sorted by name."""
    return {p.stem.removeprefix("bench_"): p for p in sorted(HERE.glob("bench_*.py"))}


def summary(path: Path) -> str:
    """The first line of a benchmark's docstring (what it measures)."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    return doc.splitlines()[0] if doc else ""


def select(names: list[str], known: dict[str, Path]) -> list[Path]:
    """The files of `names` (`db`, `bench_db` or `bench_db.py`), all when none; SystemExit naming
    the unknown ones."""
    if not names:
        return list(known.values())
    wanted = [n.removesuffix(".py").removeprefix("bench_") for n in names]
    unknown = [n for n, w in zip(names, wanted) if w not in known]
    if unknown:
        raise SystemExit(f"no speed benchmark {', '.join(unknown)}; known: {', '.join(known)}")
    return [known[w] for w in wanted]


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run the chosen benchmarks; the exit status of the first that failed, else 0."""
    argv = sys.argv[1:] if argv is None else argv
    own, extra = (argv[:argv.index("--")], argv[argv.index("--") + 1:]) if "--" in argv else (argv, [])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="benchmarks to run (default: all), e.g. db or bench_db.py")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    args = parser.parse_args(own)
    known = benchmarks()
    if args.list:
        for name, path in known.items():
            print(f"{name:16} {summary(path)}")
        return 0
    files = select(args.names, known)
    if extra and len(files) != 1:
        raise SystemExit("arguments after `--` go to one benchmark: name exactly one")
    for path in files:
        print(f"== {path.relative_to(ROOT)}", flush=True)
        started = time.perf_counter()
        status = subprocess.run([sys.executable, str(path), *extra], cwd=ROOT).returncode
        print(f"== {path.name}: exit {status}, {time.perf_counter() - started:.1f} s wall", flush=True)
        if status:
            return status
    return 0


if __name__ == "__main__":
    sys.exit(main())
