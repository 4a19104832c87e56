"""The duplicate-click rule, one definition (issue 36 item 4); pure, no database.

An action sent again under an action key already recorded (a double click, a page's repeated
event, a reload) is answered with the recorded attempt and writes nothing. Under the same key, an
action that is not the recorded one (another point, position, kind, task, pair or choice) is
another view's (a second window of the session): it is refused as stale, nothing recorded.

Where it is applied: `db.recording.record_attempt` keeps it in the write's transaction (the
authority, for keys recorded in between or elsewhere); `SessionEngine` answers it first from the
action's one read of the session (`recorded_in`) and compares with `same_action`, both here; the
app's pages only pass what they showed and show the engine's answer (a stale refusal's notice).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Optional

from db.values import Attempt, SessionState

# two positions closer than this are the same action (the square and the slider send floats)
SAME_POSITION = 1e-9


def asked_latent(values: Any) -> dict[str, Any]:
    """{"latent": (floats)} of the position a page sent, for `same_action`; {} when it is not a
    list of numbers (the action itself refuses it)."""
    try:
        return {"latent": tuple(float(x) for x in values)}
    except (TypeError, ValueError):
        return {}


def same_action(recorded: Attempt, asked: Mapping[str, Any]) -> bool:
    """True if `recorded` is the action `asked` describes (its attempt fields as the page sent
    them, e.g. latent=(0.2, -0.4), choice=1): tuples agree element by element to SAME_POSITION
    (None only with None), other fields exactly; fields not asked are not compared."""
    for name, want in asked.items():
        have = getattr(recorded, name)
        if isinstance(want, tuple):
            same = len(have) >= len(want) and all(
                (w is None and h is None) or (w is not None and h is not None and abs(float(h) - float(w)) <= SAME_POSITION)
                for h, w in zip(have, want))
        else:
            same = have == want
        if not same:
            return False
    return True


def recorded_in(state: SessionState, action_key: Optional[str]) -> Optional[tuple[Attempt, str]]:
    """(the attempt recorded under `action_key` in this session, its target's status), or None
    (also for no key)."""
    if not action_key:
        return None
    for block in state.blocks:
        for target in block.targets:
            for a in target.attempts:
                if a.action_key == action_key:
                    return a, target.status
    return None
