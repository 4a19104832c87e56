"""The methods a benchmark comparison trains when none are named, per profile (`pecan-study
benchmark`, `--heldout`). Kept free of torch so the CLI starts fast; every name is a method of
`pecan.methods.PROFILES[profile]` (tested). `pecan-measured` is left out: it needs an env's
differentiable style measure."""

from __future__ import annotations

DEFAULT_COMPARISON: dict[str, tuple[str, ...]] = {
    "ours": ("pecan", "pecan-no-corners", "pecan-paper", "ours-l", "ours-x", "segma", "jointvae-low",
             "jointvae-high"),
    "paper": ("pecan", "ours-l", "ours-x", "segma", "jointvae-low", "jointvae-high"),
}
