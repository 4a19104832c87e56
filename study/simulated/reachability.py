"""How many targets a square-interface model can reach at all: the ceiling for any clicker.

Decodes an n × n grid of clicks for every task with the engine's resources, measures each task's
style, and counts the targets (sampled like the engine samples them: `study.engine.targets`) for
which some click is within tolerance in every task at once.

    .venv/bin/python -m study.simulated.reachability [protocol] [grid] [n_targets]
"""

from __future__ import annotations

import sys

import numpy as np


def reachable_fraction(resources, protocol, grid: int = 33, n_targets: int = 400, seed: int = 0) -> float:
    """Fraction of `n_targets` sampled targets some grid click reaches in every task."""
    from study.engine.targets import sample_style

    model = resources.models["pecan"]
    u = np.linspace(-1.0, 1.0, grid)
    styles = []
    for a in u:
        for b in u:
            row = []
            for task, states in model.decode_all(np.array([a, b]), protocol.tasks).items():
                try:
                    row.append(resources.measure(states, task, resources.dt))
                except ValueError:
                    row.append((np.nan, np.nan))
            styles.append(row)
    s = np.asarray(styles, dtype=np.float64)  # (clicks, tasks, 2)
    rng = np.random.default_rng(seed)
    ranges = resources.style_ranges(None)
    sp = protocol.sampling
    targets = np.array([sample_style(rng, ranges, sp.margin, resources.demo_styles, sp.min_distance_from_demos)
                        for _ in range(n_targets)])
    tol = np.asarray(protocol.tolerance, dtype=np.float64)
    diff = np.abs(s[None] - targets[:, None, None, :])  # (targets, clicks, tasks, 2)
    ok = np.all(diff <= tol, axis=(2, 3))
    return float(ok.any(axis=1).mean())


if __name__ == "__main__":
    from study import models
    from study.protocols import load_protocol

    proto = load_protocol(sys.argv[1] if len(sys.argv) > 1 else "followup")
    g = int(sys.argv[2]) if len(sys.argv) > 2 else 33
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 400
    frac = reachable_fraction(models.load_resources(proto, "reachability"), proto, g, n)
    print(f"{proto.id}: {frac:.1%} of {n} sampled targets are reachable in every task on a {g}x{g} grid")
