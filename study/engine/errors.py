"""The engine's one error type: a clear, one-line message the app shows as is."""

from __future__ import annotations


class EngineError(ValueError):
    """A refused action or an unusable session (bad token, missing models, bad input, wrong step).

    `kind` is a short machine-readable reason (e.g. "bad_token", "outside_square", "wrong_step").
    """

    def __init__(self, message: str, kind: str = "error"):
        super().__init__(message)
        self.kind = kind
