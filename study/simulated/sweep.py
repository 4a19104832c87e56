"""Sweep the participant models' parameters over pilots of one protocol, one row per (cell, method).

Each cell of perception noise × APReL rationality runs `run_pilot` with the same master seed (so
the same participants meet the same targets; only the parameters differ) into its own SQLite file
under `work_dir`, then `summarize`s it. Perception noise drives the PECAN clicker and slider user,
rationality the APReL responder.
"""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path
from typing import Callable, Optional, Sequence

from study.simulated.params import ParticipantParams
from study.simulated.pilot import run_pilot
from study.simulated.summary import MEASURES, summarize

COLUMNS = ("protocol", "perception_noise", "rationality", "method", "n",
           *(f"{m}_{s}" for m in MEASURES for s in ("mean", "se")), "seconds")


def run_sweep(
    protocol: str,
    noises: Sequence[float],
    rationalities: Sequence[float],
    participants: int,
    seed: int,
    out_csv: str | Path,
    base: Optional[ParticipantParams] = None,
    work_dir: Optional[str | Path] = None,
    workers: int = 1,
    progress: Optional[Callable[[str], None]] = None,
) -> list[dict]:
    """Run every cell, write `out_csv` (COLUMNS) and return its rows."""
    from study.protocols import load_protocol

    conditions = list(load_protocol(protocol).conditions)
    base = base or ParticipantParams()
    work = Path(work_dir) if work_dir else Path(tempfile.mkdtemp(prefix="pilot-sweep-"))
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for noise in noises:
        for beta in rationalities:
            params = base.replace(perception_noise=float(noise), rationality=float(beta))
            url = f"sqlite:///{work / f'sweep-{protocol}-{seed}-n{noise:g}-b{beta:g}.sqlite'}"
            result = run_pilot(protocol, participants, seed, url, params, fresh=True, workers=workers)
            for method, figures in summarize(url, protocol, conditions).items():
                row = {"protocol": protocol, "perception_noise": noise, "rationality": beta, "method": method,
                       "n": figures["attempts"]["n"], "seconds": round(result.seconds, 1)}
                for m in MEASURES:
                    row[f"{m}_mean"], row[f"{m}_se"] = figures[m]["mean"], figures[m]["se"]
                rows.append(row)
            if progress is not None:
                progress(f"noise {noise:g}, beta {beta:g}: {result.seconds:.0f} s, {len(result.failures)} failed")
    out = Path(out_csv)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return rows
