"""The engine with the real pieces: driving PECAN + highway-env measure/render + APReL pools, and
per-participant robot PECAN/SeGMA + the pybullet backend (slow: trains models)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from db import enrollment
from db.session import init_db
from db.models import utcnow
from study import models
from study.engine import SessionEngine
from study.protocols import load_protocol

pytestmark = pytest.mark.slow


@pytest.fixture()
def db(tmp_path: Path, monkeypatch):
    monkeypatch.setenv("PECAN_STUDY_MODELS_DIR", str(tmp_path / "models"))
    models.clear_cache()
    engine = init_db(f"sqlite:///{tmp_path / 'real.sqlite'}")
    for sid in ("robot", "driving"):
        p = load_protocol(sid)
        enrollment.ensure_study(engine, p.id, p.title, p.conditions, now=utcnow())
    yield engine
    models.clear_cache()
    engine.dispose()


def test_driving_session_with_real_model_and_aprel(db) -> None:
    from study.envs.driving import render_trajectory

    reg = enrollment.register_participant(db, "R01", "driving", now=utcnow())
    eng = SessionEngine.open(db, reg.token, resources=models.load_resources)
    eng.accept_consent(); eng.finish_instructions()
    step = eng.step()
    assert step.method == "pecan"
    corners = eng.corners()
    speeds = [style[0] for z in corners.values() for _, style in z.values()]
    assert max(speeds) - min(speeds) > 20  # the corners span the speed range
    r = eng.click((0.0, 0.0), action_key="real-1")
    assert len(r.outcomes) == 2 and all(40 - 10 < o.style[0] < 100 + 10 for o in r.outcomes)
    for task, states in r.trajectories.items():
        assert render_trajectory(states, task, eng.resources.dt, fmt="gif")[:3] == b"GIF"
    # finish PECAN quickly (exhaust or succeed), then one APReL answer
    while (s := eng.step()).kind == "target":
        eng.click(tuple(np.random.default_rng(s.target.real_attempts).uniform(-1, 1, 2)), action_key=f"r{s.target.real_attempts}")
    eng.submit_questionnaire("pecan", {i: 4 for i, _, _ in eng.step().items})
    q = eng.next_query()
    assert q.a != q.b and q.states_a.shape[1] == 4
    a = eng.answer_query(1, action_key="real-q1")
    assert {o.task for o in a.outcomes} == {"highway", "intersection"}


def test_robot_session_with_real_models_and_backend(db) -> None:
    models.prepare_robot_models("R02", tries=2)
    reg = enrollment.register_participant(db, "R02", "robot", now=utcnow())
    eng = SessionEngine.open(db, reg.token, resources=models.load_resources)
    eng.accept_consent(); eng.finish_instructions()
    t = eng.step().target
    assert t.task == "handover_plate"
    pv = eng.slider(0.0, t.task, True, action_key="rp1")
    ex = eng.slider(0.0, t.task, False, action_key="rx1")
    assert not pv.is_real and ex.is_real
    if ex.outcomes:  # a refused motion is recorded without outcomes
        lo, hi = load_protocol("robot").tolerance[0], 100.0
        assert 0 < ex.outcomes[0].style[0] < hi and ex.task_error is not None and lo > 0
