"""Showing what an attempt achieved: animations per task, achieved style, tolerance flags."""

from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np
import streamlit as st

from db import event_log
from db.values import Attempt
from study.app import media
from study.domain import StyleDim, StudyDomain
from study.engine import AttemptResult, EngineError, Outcome, SessionEngine, TargetView
from study.engine.scoring import dimension_checks, within_dim

# how many decimals beyond a dimension's own a display may add to agree with the verdict
MAX_EXTRA_DECIMALS = 6
STALE_NOTICE = "stale_notice"  # session-state key: a refusal shown above whatever step comes next


def refused_as_stale(exc: Exception) -> bool:
    """Keep a stale-step refusal (another window moved the session on; a questionnaire already
    submitted there; a write the database refused because the step ended) for the next run's
    page, which shows the current step; True if `exc` was one."""
    if isinstance(exc, EngineError) and exc.kind in ("stale_step", "already_submitted", "refused"):
        st.session_state[STALE_NOTICE] = str(exc)
        return True
    return False


def within_text(within: bool) -> str:
    """The tolerance check as coloured words (no emoji: not every browser has the font)."""
    return ":green[**within tolerance**]" if within else ":red[**not within tolerance**]"


def mark(within: bool) -> str:
    """✓ / ✗ (text dingbats, not emoji), coloured."""
    return ":green[**✓**]" if within else ":red[**✗**]"


def display_pair(dim: StyleDim, value: float, target: float, tolerance: float, within: bool) -> tuple[str, str]:
    """(value with its unit, target) rounded for display only after the verdict `within` (computed
    unrounded), so that the shown value checked against the shown target gives the same verdict:
    with the dimension's decimals, or as many more as that takes. A target that the dimension's
    decimals show exactly stays as it is ("18.96 ft" against "24 ± 5"); one they round gets the
    same decimals as the value (17.2156 ft against 22.28 ± 5 shows "17.2 ft (target 22.3 ± 5)",
    not "17.215633864128595 ft (target 22 ± 5)", which looks within)."""
    value, target = float(value), float(target)
    target_exact = round(target, dim.decimals) == target
    for decimals in range(dim.decimals, dim.decimals + MAX_EXTRA_DECIMALS + 1):
        t_dec = dim.decimals if target_exact else decimals
        if within_dim(round(value, decimals), round(target, t_dec), tolerance) == within:
            return f"{value:.{decimals}f} {dim.unit}", f"{target:.{t_dec}f}"
    return f"{value!r} {dim.unit}", repr(target)  # closer to the edge than a millionth: full digits


def display_value(dim: StyleDim, value: float, target: float, tolerance: float, within: bool) -> str:
    """The value part of `display_pair` (e.g. "18.96 ft")."""
    return display_pair(dim, value, target, tolerance, within)[0]


def dimensions_text(domain: StudyDomain, style: Sequence[float], target: Sequence[float], tolerance: Sequence[float]) -> str:
    """Per style dimension the measured value, the target and ✓/✗, e.g.
    "max speed **71 km/h** (target 70 ± 15) ✓ · min gap **17.2 ft** (target 22.3 ± 5) ✗"; the
    marks come from the unrounded values (`study.engine.scoring.dimension_checks`), the shown
    numbers agree with them (`display_pair`)."""
    checks = dimension_checks(style, target, tolerance)
    parts = []
    for d, v, t, tol, ok in zip(domain.dims, style, target, tolerance, checks):
        shown_v, shown_t = display_pair(d, v, t, tol, ok)
        parts.append(f"{d.short} **{shown_v}** (target {shown_t} ± {tol:g}) {mark(ok)}")
    return " · ".join(parts)


def outcome_text(domain: StudyDomain, o: Outcome, target: Sequence[float], tolerance: Sequence[float]) -> str:
    """An outcome as "<task>: <dimension> **value unit** (target t ± tol) ✓ · …" (the domain's words)."""
    return f"{domain.task_name(o.task)}: {dimensions_text(domain, o.style, target, tolerance)}"


def executed_caption(eng: SessionEngine) -> str:
    """What ran the motion: "the robot" only for a backend that says it drives a real arm
    (`is_real_robot = True`); the simulated backend (and any other) is "the simulated robot"."""
    real = bool(getattr(eng.resources.backend, "is_real_robot", False))
    return "Executed on the robot" if real else "Executed on the simulated robot"


def show_contacts(details: Optional[dict[str, Any]]) -> None:
    """What the executed motion touched (recorded with the attempt): contacts with the user first,
    e.g. "the carried cup touched the user at waypoint 7.3"; nothing when nothing touched."""
    touched = [str(c) for c in (details or {}).get("contacts", ())]
    if not touched:
        return
    user = [c for c in touched if "user" in c]
    other = [c for c in touched if "user" not in c]
    if user:
        st.warning("**Contact with you** during this motion: " + "; ".join(user) + ".")
    if other:
        st.caption("Other contacts during this motion: " + "; ".join(other) + ".")


def show_driving(eng: SessionEngine, trajectories: dict[str, Any], outcomes: Sequence[Outcome], title: str,
                 target: Sequence[float], tolerance: Sequence[float]) -> None:
    """Both tasks side by side with their achieved style checked against `target` ± `tolerance`."""
    st.markdown(f"**{title}**")
    by_task = {o.task: o for o in outcomes}
    media.prefetch_driving(eng.resources, [(states, task) for task, states in trajectories.items()])
    cols = st.columns(max(1, len(trajectories)))
    for col, (task, states) in zip(cols, trajectories.items()):
        with col:
            media.show(lambda s=states, t=task: media.driving_gif(eng.resources, s, t), eng.domain.task_name(task), eng)
            if task in by_task:
                st.markdown(outcome_text(eng.domain, by_task[task], target, tolerance))
            else:
                st.warning(f"{eng.domain.task_name(task)}: the style of this behaviour could not be measured.")


CONTINUED_EVENT = "result_continued"  # the participant left a target's ended page (payload: target_id)


def trajectories_of(eng: SessionEngine, method: Optional[str], attempt: Attempt) -> dict[str, Any]:
    """The clips' trajectories of a recorded attempt, recomputed from what the database holds (the
    models are deterministic): a click decoded again in every task, a query's learned behaviours
    from the data set, a slider position decoded in its task (the commanded path: for the
    simulated robot what it executes). Empty if nothing can be shown (a refused motion, no model)."""
    res = eng.resources
    try:
        if attempt.kind == "query":
            learned = (attempt.details or {}).get("learned") or {}
            return {task: res.dataset_states[int(i)] for task, i in learned.items()}
        if (attempt.details or {}).get("refused") or method is None:
            return {}
        model = res.models[method]
        if attempt.kind == "click":
            return model.decode_all(np.asarray(attempt.latent[:2], dtype=np.float64), eng.protocol.tasks)
        return {attempt.task: np.asarray(model.decode_task(np.array([float(attempt.latent[0])]), attempt.task))}
    except Exception as exc:  # shown as text only; the attempt itself is safe in the database
        eng.log("error", f"the clips of attempt {attempt.id} could not be recomputed: {exc}", reason="restore")
        return {}


def restored_result(eng: SessionEngine, method: Optional[str], attempt: Attempt, status: str) -> AttemptResult:
    """A recorded attempt as the result a page shows, clips recomputed (kept per browser session)."""
    key = f"restored:{attempt.id}"
    if key not in st.session_state:
        st.session_state[key] = trajectories_of(eng, method, attempt)
    return AttemptResult(attempt, status, st.session_state[key])


def restored(eng: SessionEngine, target: TargetView, method: Optional[str]) -> Optional[AttemptResult]:
    """The target's last result rebuilt from the database (after a reload), or None."""
    if not target.history:
        return None
    result = restored_result(eng, method, target.history[-1], "open")
    st.session_state["last_result"] = (target.target_id, result)
    return result


def _pending_ended(eng: SessionEngine) -> Optional[tuple[AttemptResult, tuple[float, ...], tuple[float, ...]]]:
    """From the database: the session's latest attempt if it ended its target (success, or the
    last allowed real attempt) and the participant has not pressed Continue on its page since."""
    state = eng.state
    latest = None
    for b in state.blocks:
        for t in b.targets:
            if t.attempts and (latest is None or t.attempts[-1].id > latest[1].attempts[-1].id):
                latest = (b, t)
    if latest is None:
        return None
    block, target = latest
    a = target.attempts[-1]
    ended_by_it = bool(a.success) or (a.is_real and target.limit is not None and target.real_attempts >= target.limit)
    if target.status == "open" or not ended_by_it:
        return None
    if any(p.get("target_id") == target.id for p in event_log.session_event_payloads(eng.engine, eng.session_id, CONTINUED_EVENT)):
        return None
    return restored_result(eng, block.method, a, target.status), tuple(target.style), tuple(target.tolerance)


def ended_page(eng: SessionEngine) -> bool:
    """After a target ended, show its last result and wait for Continue (True if shown).

    Restored from the database after a reload: the page stays until Continue is pressed (an
    event `result_continued` with the target's id), so a reload never skips it.
    """
    ended: Optional[tuple[AttemptResult, tuple[float, ...], tuple[float, ...]]] = st.session_state.get("ended")
    if ended is None:
        ended = _pending_ended(eng)
        if ended is None:
            return False
        st.session_state["ended"] = ended
    result, target, tolerance = ended
    st.title("Target reached!" if result.target_status == "succeeded" else "No attempts left for this target")
    if (result.details or {}).get("refused"):
        st.warning(f"The robot could not perform the last motion ({result.details['refused']}).")
    elif eng.domain.id == "driving":
        show_driving(eng, result.trajectories, result.outcomes,
                     f"Your click {result.number}" if result.kind == "click" else "What the system learned from your answers",
                     target, tolerance)
    else:
        for task, path in result.trajectories.items():
            media.show(lambda p=path, k=task: media.robot_gif(eng.resources, p, k), executed_caption(eng), eng)
        for o in result.outcomes:
            st.markdown(outcome_text(eng.domain, o, target, tolerance))
        show_contacts(result.details)
    if st.button("Continue", type="primary", key=f"ended_go_{result.attempt_id}"):
        eng.log(CONTINUED_EVENT, target_id=int(result.attempt.target_id))
        st.session_state.pop("ended", None)
        st.session_state.pop("last_result", None)
        st.rerun()
    return True


def current(target_id: int) -> AttemptResult | None:
    """The last result of this target in this browser session, if any."""
    last = st.session_state.get("last_result")
    return last[1] if last and last[0] == target_id else None


def remember(target: TargetView, result: AttemptResult) -> None:
    """Keep the result to show; a result that ended its target gets the ended page first (with
    the target and tolerance it was checked against: the next step is already another target)."""
    st.session_state["last_result"] = (target.target_id, result)
    if result.target_status != "open":
        st.session_state["ended"] = (result, tuple(target.style), tuple(target.tolerance))
