"""Showing what an attempt achieved: animations per task, achieved style, tolerance flags."""

from __future__ import annotations

from typing import Any, Optional, Sequence

import streamlit as st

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


def display_value(dim: StyleDim, value: float, target: float, tolerance: float, within: bool) -> str:
    """`value` rounded for display only after the verdict `within` (computed unrounded): with the
    dimension's decimals, or as many more as it takes for the shown value, checked against the
    shown target, to give the same verdict (e.g. 18.96 ft against 24 ± 5 ft shows "18.96 ft", not
    "19 ft")."""
    shown_target = round(float(target), dim.decimals)
    for decimals in range(dim.decimals, dim.decimals + MAX_EXTRA_DECIMALS + 1):
        if within_dim(round(float(value), decimals), shown_target, tolerance) == within:
            return f"{value:.{decimals}f} {dim.unit}"
    return f"{value!r} {dim.unit}"  # a value closer to the edge than a millionth: its full digits


def dimensions_text(domain: StudyDomain, style: Sequence[float], target: Sequence[float], tolerance: Sequence[float]) -> str:
    """Per style dimension the measured value, the target and ✓/✗, e.g.
    "max speed **71 km/h** (target 70 ± 15) ✓ · min gap **18.96 ft** (target 24 ± 5) ✗"; the
    marks come from the unrounded values (`study.engine.scoring.dimension_checks`)."""
    checks = dimension_checks(style, target, tolerance)
    return " · ".join(
        f"{d.short} **{display_value(d, v, t, tol, ok)}** (target {t:.{d.decimals}f} ± {tol:g}) {mark(ok)}"
        for d, v, t, tol, ok in zip(domain.dims, style, target, tolerance, checks))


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
    cols = st.columns(max(1, len(trajectories)))
    for col, (task, states) in zip(cols, trajectories.items()):
        with col:
            media.show(lambda s=states, t=task: media.driving_gif(eng.resources, s, t), eng.domain.task_name(task), eng)
            if task in by_task:
                st.markdown(outcome_text(eng.domain, by_task[task], target, tolerance))
            else:
                st.warning(f"{eng.domain.task_name(task)}: the style of this behaviour could not be measured.")


def ended_page(eng: SessionEngine) -> bool:
    """After a target ended, show its last result and wait for Continue (True if shown).

    Browser-session state only: the attempt is already in the database, so a refresh simply
    skips this page.
    """
    ended: Optional[tuple[AttemptResult, tuple[float, ...], tuple[float, ...]]] = st.session_state.get("ended")
    if ended is None:
        return False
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
