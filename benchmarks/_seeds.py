"""`--seeds` for the benchmark scripts: one parser and one message for every script that takes it."""

from __future__ import annotations


def parse_seeds(text: str) -> list[int]:
    """'0,1,2' -> [0, 1, 2]; SystemExit naming the problem unless at least one integer >= 0."""
    try:
        seeds = [int(s) for s in text.split(",")]
    except ValueError:
        raise SystemExit(f"--seeds must be comma-separated integers; got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise SystemExit(f"--seeds needs at least one seed >= 0; got {text!r}")
    return seeds
