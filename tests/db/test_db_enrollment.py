"""db.enrollment: declining consent, reinstating a withdrawn participant, the anonymous study link."""

from __future__ import annotations

import datetime as dt

import pytest
from sqlalchemy import select

from db import models as m
from db import enrollment, errors, questionnaires, study_links, study_sessions
from db.session import session_scope
from db.values import CONSENT_EVENT

T0 = dt.datetime(2026, 12, 15, 9, 0, tzinfo=dt.timezone.utc)


def _study(engine, sid: str = "driving") -> None:
    enrollment.ensure_study(engine, sid, "Driving", ["pecan", "aprel"], now=T0)


def _session(engine, code: str):
    with session_scope(engine, read_only=True) as s:
        return s.scalar(select(m.Session).join(m.Participant).where(m.Participant.code == code))


def _events(engine, kind: str) -> list:
    with session_scope(engine, read_only=True) as s:
        return list(s.scalars(select(m.Event).where(m.Event.kind == kind)))


def test_decline_sets_status_and_one_event_and_is_refused_after_consent(engine) -> None:
    _study(engine)
    a = enrollment.register_participant(engine, "D01", "driving", now=T0)
    b = enrollment.register_participant(engine, "D02", "driving", now=T0)
    assert enrollment.record_decline(engine, a.session_id, now=T0) is True
    assert enrollment.record_decline(engine, a.session_id, now=T0) is False  # a double click: one row
    sess = _session(engine, "D01")
    assert sess.status == "declined" and sess.ended_at is not None
    assert len(_events(engine, enrollment.DECLINE_EVENT)) == 1
    study_sessions.record_consent(engine, a.session_id, now=T0)  # another window's consent changes nothing
    assert _session(engine, "D01").status == "declined" and not _events(engine, CONSENT_EVENT)
    study_sessions.record_consent(engine, b.session_id, now=T0)
    assert enrollment.record_decline(engine, b.session_id, now=T0) is False
    assert _session(engine, "D02").status == "in_progress"


def test_declined_sessions_do_not_count_for_the_order_balance(engine) -> None:
    _study(engine)
    first = enrollment.register_participant(engine, "D03", "driving", now=T0)
    enrollment.record_decline(engine, first.session_id, now=T0)
    nxt = enrollment.register_participant(engine, "D04", "driving", now=T0)
    assert nxt.order_index == first.order_index == 0  # the declined one's order is handed out again


def test_reinstate_restores_the_status_before_withdrawal(engine) -> None:
    _study(engine)
    reg = enrollment.register_participant(engine, "R01", "driving", now=T0)
    study_sessions.record_consent(engine, reg.session_id, now=T0)
    enrollment.withdraw_participant(engine, "R01", now=T0 + dt.timedelta(minutes=5))
    assert _session(engine, "R01").status == "withdrawn"
    assert enrollment.reinstate_participant(engine, "R01", now=T0 + dt.timedelta(minutes=6)) == 1
    sess = _session(engine, "R01")
    assert sess.status == "in_progress" and sess.ended_at is None
    with session_scope(engine, read_only=True) as s:
        assert s.scalar(select(m.Participant.withdrawn).where(m.Participant.code == "R01")) is False
    with pytest.raises(ValueError, match="is not withdrawn"):
        enrollment.reinstate_participant(engine, "R01", now=T0)
    with pytest.raises(ValueError, match="unknown participant code"):
        enrollment.reinstate_participant(engine, "R99", now=T0)


def test_reinstate_a_completed_session_gives_completed_back(engine) -> None:
    _study(engine)
    reg = enrollment.register_participant(engine, "R02", "driving", now=T0)
    study_sessions.record_consent(engine, reg.session_id, now=T0)
    questionnaires.complete_session(engine, reg.session_id, {}, now=T0 + dt.timedelta(hours=1))
    enrollment.withdraw_participant(engine, "R02", now=T0 + dt.timedelta(hours=2))
    enrollment.reinstate_participant(engine, "R02", now=T0 + dt.timedelta(hours=3))
    sess = _session(engine, "R02")
    assert sess.status == "completed" and sess.ended_at == T0 + dt.timedelta(hours=1)


def test_study_link_open_join_close_renew(engine) -> None:
    _study(engine)
    assert study_links.get_study_link(engine, "driving") is None
    with pytest.raises(ValueError, match="unknown study"):
        study_links.open_study_link(engine, "robot", now=T0)
    link = study_links.open_study_link(engine, "driving", now=T0)
    assert link.open and len(link.join_key) >= 16
    orders = [study_links.join_study(engine, "driving", link.join_key, now=T0) for _ in range(4)]
    assert [r.order_index for r in orders] == [0, 1, 0, 1]  # counterbalanced like any registration
    assert all(r.code.startswith("W") and len(r.code) == 11 for r in orders)
    assert len({r.token for r in orders}) == 4
    assert study_links.get_study_link(engine, "driving").joined == 4
    assert len(_events(engine, study_links.JOIN_EVENT)) == 4
    with pytest.raises(errors.BadStudyLink):
        study_links.join_study(engine, "driving", "wrong-key", now=T0)
    with pytest.raises(errors.BadStudyLink):
        study_links.join_study(engine, "nope", link.join_key, now=T0)
    study_links.close_study_link(engine, "driving", now=T0)
    with pytest.raises(errors.StudyClosed):
        study_links.join_study(engine, "driving", link.join_key, now=T0)
    renewed = study_links.new_study_link(engine, "driving", now=T0)
    assert renewed.open and renewed.join_key != link.join_key
    with pytest.raises(errors.BadStudyLink):  # the old link no longer works
        study_links.join_study(engine, "driving", link.join_key, now=T0)
    with session_scope(engine, read_only=True) as s:
        assert s.scalar(select(m.Session.id).where(m.Session.status != "registered")) is None
    assert len(study_sessions.list_sessions(engine, "driving")) == 4  # refused joins registered nobody
