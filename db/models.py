"""The study database schema (SQLAlchemy 2 typed ORM).

One row is one observation. Dependent variables are real columns (not JSON blobs) so that an
analyst can query them directly; JSON columns only hold descriptive extras.

Units: styles are stored in the task's own units — driving: style_1 = maximum speed (km/h),
style_2 = minimum bumper-to-bumper distance (ft); robot arm: style_1 = distance kept from the user
(cm), style_2 is NULL. Times are UTC; decision times are milliseconds.

Who stamps the times: every write of `db` sets them from its caller's explicit `now` (the
session engine's clock), so timestamps and decision times share one clock. The `default=utcnow`
column defaults (`db.clock`) only fill rows built directly with the ORM (test fixtures, hand-made
rows).
"""

from __future__ import annotations

import datetime as dt
from typing import Any, Optional

from sqlalchemy import (
    JSON,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    MetaData,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    func,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from db.clock import utcnow  # the column defaults' clock (importable here as before)


class UTCDateTime(TypeDecorator[dt.datetime]):
    """A timestamp stored in UTC and always read back timezone-aware (UTC).

    SQLite keeps no time zone, PostgreSQL does; this type makes both return aware UTC datetimes.
    Aware values are converted to UTC before storing; naive values are taken to be UTC already.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(
        self, value: Optional[dt.datetime], dialect: Any
    ) -> Optional[dt.datetime]:
        """Convert to UTC before storing."""
        if value is not None and not isinstance(value, dt.datetime):
            raise TypeError(f"expected a datetime, got {type(value).__name__}")
        return as_utc(value)

    def process_result_value(
        self, value: Optional[dt.datetime], dialect: Any
    ) -> Optional[dt.datetime]:
        """Read back as an aware UTC datetime."""
        return as_utc(value)


def as_utc(value: Optional[dt.datetime]) -> Optional[dt.datetime]:
    """`value` as an aware UTC datetime (naive values are taken to be UTC); None stays None."""
    if value is None:
        return None
    if value.tzinfo is None:
        return value.replace(tzinfo=dt.timezone.utc)
    return value.astimezone(dt.timezone.utc)


# Named constraints and indexes, so future migrations (SQLite batch mode) can address them.
# Check constraints keep the explicit names given below.
NAMING_CONVENTION = {
    "pk": "pk_%(table_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
}


class Base(DeclarativeBase):
    """Declarative base of every table."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Study(Base):
    """A study (protocol) participants are enrolled in: `robot`, `driving` or `followup`."""

    __tablename__ = "studies"

    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    title: Mapped[str] = mapped_column(String(200))
    # method ids of the conditions, e.g. ["pecan", "segma"]; the counterbalanced orders are
    # permutations of this list.
    conditions: Mapped[list[Any]] = mapped_column(JSON)
    protocol_version: Mapped[str] = mapped_column(String(64), default="1")
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)

    sessions: Mapped[list["Session"]] = relationship(back_populates="study")


class Participant(Base):
    """A pseudonymous participant. Only a code is stored: no names, no e-mail addresses."""

    __tablename__ = "participants"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    code: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    # withdrawn participants are kept (audit trail) but excluded from analysis
    withdrawn: Mapped[bool] = mapped_column(default=False)
    withdrawn_at: Mapped[Optional[dt.datetime]] = mapped_column(UTCDateTime())
    notes: Mapped[Optional[str]] = mapped_column(Text)

    sessions: Mapped[list["Session"]] = relationship(
        back_populates="participant", cascade="all, delete-orphan"
    )


class Session(Base):
    """One participant taking part in one study: the assigned condition order and progress."""

    __tablename__ = "sessions"
    __table_args__ = (UniqueConstraint("participant_id", "study_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"))
    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id"))
    # 0-based enrollment rank within the study (counts every enrollment, withdrawn ones too)
    enrollment_index: Mapped[int] = mapped_column(Integer)
    # index of the counterbalanced order (row of the balanced Latin square / alternation)
    order_index: Mapped[int] = mapped_column(Integer)
    condition_order: Mapped[list[Any]] = mapped_column(JSON)
    # registered -> in_progress -> completed; or withdrawn; or declined (no consent)
    status: Mapped[str] = mapped_column(String(32), default="registered")
    # secret token in the participant link; resumes the session after a refresh or restart
    token: Mapped[Optional[str]] = mapped_column(String(128), unique=True)
    # where the participant is (engine-defined step id), so a restart resumes there
    current_step: Mapped[Optional[str]] = mapped_column(String(200))
    seed: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    started_at: Mapped[Optional[dt.datetime]] = mapped_column(UTCDateTime())
    ended_at: Mapped[Optional[dt.datetime]] = mapped_column(UTCDateTime())
    simulated: Mapped[bool] = mapped_column(default=False)

    participant: Mapped[Participant] = relationship(back_populates="sessions")
    study: Mapped[Study] = relationship(back_populates="sessions")
    blocks: Mapped[list["Block"]] = relationship(
        back_populates="session", cascade="all, delete-orphan"
    )


class Block(Base):
    """A session's stretch with one method (condition), practice or test."""

    __tablename__ = "blocks"
    __table_args__ = (
        UniqueConstraint("session_id", "method", "kind"),
        CheckConstraint("kind IN ('practice', 'test')", name="block_kind"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    method: Mapped[str] = mapped_column(String(64))
    position: Mapped[int] = mapped_column(Integer)  # 0-based position in the condition order
    kind: Mapped[str] = mapped_column(String(16), default="test")
    started_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    ended_at: Mapped[Optional[dt.datetime]] = mapped_column(UTCDateTime())
    skipped: Mapped[bool] = mapped_column(default=False)  # practice skipped by the experimenter

    session: Mapped[Session] = relationship(back_populates="blocks")
    targets: Mapped[list["Target"]] = relationship(
        back_populates="block", cascade="all, delete-orphan"
    )


class Target(Base):
    """A target style the participant must reach within a block (optionally in one task)."""

    __tablename__ = "targets"
    __table_args__ = (UniqueConstraint("block_id", "index"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    block_id: Mapped[int] = mapped_column(ForeignKey("blocks.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)  # 0-based order within the block
    task: Mapped[Optional[str]] = mapped_column(String(64))  # NULL: every task at once (driving)
    target_style_1: Mapped[float] = mapped_column(Float)
    target_style_2: Mapped[Optional[float]] = mapped_column(Float)
    tolerance_1: Mapped[float] = mapped_column(Float)
    tolerance_2: Mapped[Optional[float]] = mapped_column(Float)
    attempt_limit: Mapped[Optional[int]] = mapped_column(Integer)  # real attempts; NULL = none
    preview_allowed: Mapped[bool] = mapped_column(default=False)
    # open -> succeeded | exhausted (attempt limit reached)
    status: Mapped[str] = mapped_column(String(16), default="open")
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    finished_at: Mapped[Optional[dt.datetime]] = mapped_column(UTCDateTime())

    block: Mapped[Block] = relationship(back_populates="targets")
    attempts: Mapped[list["Attempt"]] = relationship(
        back_populates="target", cascade="all, delete-orphan"
    )


class Attempt(Base):
    """One participant action on a target: a click/slider execution, a preview, or a query answer.

    `number` counts every action on the target (1, 2, …); `is_real` separates real executions
    (which count toward the attempt limit) from simulation previews. For PECAN/SeGMA the chosen
    latent point is (latent_1, latent_2); for APReL the query is (query_a, query_b) as pool
    indices and `choice` is 0 (first preferred) or 1 (second).
    """

    __tablename__ = "attempts"
    __table_args__ = (
        UniqueConstraint("target_id", "number"),
        CheckConstraint("kind IN ('click', 'slider', 'preview', 'query')", name="attempt_kind"),
        CheckConstraint("choice IS NULL OR choice IN (0, 1)", name="attempt_choice"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    target_id: Mapped[int] = mapped_column(ForeignKey("targets.id", ondelete="CASCADE"))
    number: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(16))
    is_real: Mapped[bool] = mapped_column(default=True)
    task: Mapped[Optional[str]] = mapped_column(String(64))  # task acted in (robot); NULL = all
    latent_1: Mapped[Optional[float]] = mapped_column(Float)
    latent_2: Mapped[Optional[float]] = mapped_column(Float)
    query_a: Mapped[Optional[int]] = mapped_column(Integer)
    query_b: Mapped[Optional[int]] = mapped_column(Integer)
    choice: Mapped[Optional[int]] = mapped_column(Integer)
    # summary over tasks: style error (Euclidean in normalised units for 2D styles is NOT used;
    # driving: Euclidean distance in (km/h, ft) averaged over tasks; robot: |cm| in the task)
    style_error: Mapped[Optional[float]] = mapped_column(Float)
    task_error: Mapped[Optional[float]] = mapped_column(Float)  # robot: final position error, cm
    success: Mapped[Optional[bool]] = mapped_column()
    shown_at: Mapped[Optional[dt.datetime]] = mapped_column(UTCDateTime())
    acted_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    decision_time_ms: Mapped[Optional[float]] = mapped_column(Float)
    # the browser's own clock (performance.timeOrigin + performance.now(), Unix epoch ms by the
    # participant's computer): the stimulus on screen and the click; NULL when the page sent none
    browser_shown_ms: Mapped[Optional[float]] = mapped_column(Float)
    browser_acted_ms: Mapped[Optional[float]] = mapped_column(Float)
    # which clock decision_time_ms comes from: "browser" (acted - shown above) or "server"
    decision_time_source: Mapped[Optional[str]] = mapped_column(String(16))
    # client-generated id of the action: a double click or double submit records one row
    action_key: Mapped[Optional[str]] = mapped_column(String(128), unique=True)
    details: Mapped[Optional[dict[str, Any]]] = mapped_column(JSON)

    target: Mapped[Target] = relationship(back_populates="attempts")
    outcomes: Mapped[list["AttemptOutcome"]] = relationship(
        back_populates="attempt", cascade="all, delete-orphan"
    )


class AttemptOutcome(Base):
    """The achieved style of an attempt in one task (a driving click decodes both tasks)."""

    __tablename__ = "attempt_outcomes"
    __table_args__ = (UniqueConstraint("attempt_id", "task"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    attempt_id: Mapped[int] = mapped_column(ForeignKey("attempts.id", ondelete="CASCADE"))
    task: Mapped[str] = mapped_column(String(64))
    achieved_style_1: Mapped[float] = mapped_column(Float)
    achieved_style_2: Mapped[Optional[float]] = mapped_column(Float)
    style_error: Mapped[float] = mapped_column(Float)
    task_error: Mapped[Optional[float]] = mapped_column(Float)
    within_tolerance: Mapped[bool] = mapped_column()

    attempt: Mapped[Attempt] = relationship(back_populates="outcomes")


class QuestionnaireAnswer(Base):
    """One Likert item answered (1–7, as given: reverse scoring happens at analysis time)."""

    __tablename__ = "questionnaire_answers"
    __table_args__ = (
        UniqueConstraint("session_id", "method", "item_id"),
        CheckConstraint("value BETWEEN 1 AND 7", name="likert_range"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    # method the item is about; "final" for the end-of-session questions
    method: Mapped[str] = mapped_column(String(64))
    item_id: Mapped[str] = mapped_column(String(64))
    scale: Mapped[Optional[str]] = mapped_column(String(64))
    value: Mapped[int] = mapped_column(Integer)
    answered_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)


class OpenAnswer(Base):
    """An open-ended answer (free text, or a choice such as the preferred method)."""

    __tablename__ = "open_answers"
    __table_args__ = (UniqueConstraint("session_id", "method", "question_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    method: Mapped[str] = mapped_column(String(64))  # method asked about, or "final"
    question_id: Mapped[str] = mapped_column(String(64))
    text: Mapped[str] = mapped_column(Text)
    answered_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)


class Event(Base):
    """Event log: pages shown, errors, experimenter actions."""

    __tablename__ = "events"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[Optional[int]] = mapped_column(
        ForeignKey("sessions.id", ondelete="CASCADE"), index=True
    )
    kind: Mapped[str] = mapped_column(String(64))  # e.g. page_shown, error, withdraw
    message: Mapped[Optional[str]] = mapped_column(Text)
    payload: Mapped[Optional[dict[str, Any]]] = mapped_column(JSON)
    created_at: Mapped[dt.datetime] = mapped_column(
        UTCDateTime(), default=utcnow, server_default=func.now()
    )


class StudyLink(Base):
    """A study's anonymous link (`?study=<id>&join=<key>`): opening it registers a new participant
    with a counterbalanced order (online panels). At most one per study; `open` says whether it
    registers anyone now (closed: "this study is closed").

    `join_key` is kept in clear so that the console can show the link again: unlike a session
    token it opens nobody's data; it only lets a visitor enroll, which is what a link posted on a
    panel is for. A new key (`db.study_links.new_study_link`) makes the old link invalid.
    """

    __tablename__ = "study_links"

    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), primary_key=True)
    join_key: Mapped[str] = mapped_column(String(64), unique=True)
    open: Mapped[bool] = mapped_column(default=False)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    changed_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    # participants registered through the link so far
    joined: Mapped[int] = mapped_column(Integer, default=0)


class RegisteredPlan(Base):
    """A study's registered analysis plan (`pecan-study plan`): the plan as Markdown with its
    SHA-256, the protocol file's hash, and `frozen_at`, set when the first participant enrolls
    (`db.enrollment.register_participant`). After that a change of the protocol is refused or
    recorded as a `PlanAmendment`; `plan_hash` / `protocol_hash` / `markdown` / `plan` are then
    the amended version's."""

    __tablename__ = "analysis_plans"

    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), primary_key=True)
    plan: Mapped[dict[str, Any]] = mapped_column(JSON)  # the protocol's plan section, parsed
    protocol: Mapped[dict[str, Any]] = mapped_column(JSON)  # the whole protocol file's content
    markdown: Mapped[str] = mapped_column(Text)
    plan_hash: Mapped[str] = mapped_column(String(64))  # SHA-256 of `markdown` (hex)
    protocol_hash: Mapped[str] = mapped_column(String(64))  # SHA-256 of the protocol's content
    registered_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    frozen_at: Mapped[Optional[dt.datetime]] = mapped_column(UTCDateTime())


class PlanAmendment(Base):
    """A dated change of a frozen plan or protocol, with its reason (listed by the report)."""

    __tablename__ = "plan_amendments"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    amended_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    reason: Mapped[str] = mapped_column(Text)
    changes: Mapped[list[Any]] = mapped_column(JSON)  # the protocol fields that changed
    old_plan_hash: Mapped[str] = mapped_column(String(64))
    new_plan_hash: Mapped[str] = mapped_column(String(64))
    old_protocol_hash: Mapped[str] = mapped_column(String(64))
    new_protocol_hash: Mapped[str] = mapped_column(String(64))


class DeploymentBase(DeclarativeBase):
    """Tables about the deployment, not the study: kept in the same database (and migrated with
    it) but neither exported nor analysed, so `Base.metadata` stays the study's data."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class Setting(DeploymentBase):
    """A deployment setting kept with the data, e.g. `token_key_fingerprint` (`db.tokens`)."""

    __tablename__ = "settings"

    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(Text)


# every table the migrations make: the study's data, then the deployment's
ALL_METADATA = (Base.metadata, DeploymentBase.metadata)
