"""Run a pilot: register simulated participants and drive each through `study.engine.SessionEngine`.

Seeds: the master `seed` and the protocol → `SeedSequence([seed, crc32(protocol id)]).spawn(n)`, one
child per participant in enrollment order (so participant i is the same person in pilots of 5 or 20,
and pilots of different protocols do not share noise). A child gives (a) the participant's database seed (`child.generate_state(1)[0] & 0x7FFFFFFF`,
which the engine uses to sample that participant's targets and APReL beliefs) and (b) the
participant model's random streams (`child.spawn(1)[0]`, see `study.simulated.participant`). The
same seed, protocol, participant count and parameters give the same rows (timestamps aside).

The pilot writes to its own SQLite file by default (`data/pilot-<protocol>-<seed>.sqlite`) and
refuses the live study database (`db.session.default_url()`, i.e. `PECAN_STUDY_DB_URL`) and any
database holding a real (non-simulated) participant unless `allow_live=True`.

Durability: a pilot's own file holds simulated participants only, which the same seed makes
again row for row, so it is written with SQLite `synchronous=NORMAL` (WAL): every commit survives
a crash of the process; a crash of the machine may lose the last commits (the file stays
consistent; rerun with --fresh). With `allow_live=True` the writes keep the study database's
`synchronous=FULL`.
"""

from __future__ import annotations

import datetime as dt
import multiprocessing
import time
import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from db import enrollment, event_log, study_sessions
from db.clock import utcnow
from db.session import default_url, init_db, make_engine, parse_url
from study import models
from study.engine import ResourcesFor, SessionEngine
from study.protocols import load_protocol
from study.simulated.params import ParticipantParams
from study.simulated.participant import SimulatedParticipant

Clock = Callable[[], dt.datetime]
Progress = Callable[[int, int, str], None]  # (participants done, total, message)
ROBOT_TRAINING_SEEDS = (0, 1, 2)  # robot models are retrained with the next seed if one fails


class PilotError(ValueError):
    """A pilot cannot run as asked; the message names the problem."""


@dataclass
class PilotResult:
    """What a pilot did: where, who, how long (wall seconds), and per-participant outcomes."""

    protocol: str
    db_url: str
    seed: int
    codes: list[str]
    seconds: float
    participants: dict[str, dict[str, Any]] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)


def pilot_db_url(protocol: str, seed: int) -> str:
    """The default pilot database: a SQLite file beside the data, relative to the working directory."""
    return f"sqlite:///data/pilot-{protocol}-{seed}.sqlite"


def participant_code(protocol: str, seed: int, i: int) -> str:
    """The pseudonym of the i-th (0-based) simulated participant of a pilot."""
    return f"sim-{protocol}-{seed}-{i + 1:03d}"


def _identity(url: str) -> str:
    """A comparable form of a database URL (SQLite: the resolved file path)."""
    u = parse_url(url)
    if u.drivername.startswith("sqlite"):
        return "sqlite:" + (str(Path(u.database).resolve()) if u.database and u.database != ":memory:" else ":memory:")
    return u.render_as_string(hide_password=False)


def check_not_live(url: str, allow_live: bool) -> None:
    """PilotError if `url` is the live study database (env PECAN_STUDY_DB_URL or the default)."""
    try:
        same = _identity(url) == _identity(default_url())
    except ValueError as exc:
        raise PilotError(str(exc)) from None
    if same and not allow_live:
        raise PilotError(
            f"{url} is the live study database (PECAN_STUDY_DB_URL / default); a pilot writes "
            "simulated participants into it only with --allow-live"
        )


def _prepare_db(url: str, protocol: Any, allow_live: bool, fresh: bool, now: dt.datetime) -> Any:
    """Create/upgrade the database; refuse one with real participants or this study's sessions."""
    check_not_live(url, allow_live)
    u = parse_url(url)
    if u.drivername.startswith("sqlite") and u.database and u.database != ":memory:":
        path = Path(u.database)
        if fresh and path.exists():
            _refuse_real(url, allow_live)
            for p in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
                p.unlink(missing_ok=True)
        path.parent.mkdir(parents=True, exist_ok=True)
    elif fresh:
        raise PilotError("--fresh deletes a SQLite pilot file; for other databases use a new, empty database")
    engine = init_db(url, synchronous=pilot_synchronous(allow_live))
    _refuse_real(engine, allow_live)
    n = len(study_sessions.list_sessions(engine, protocol.id))
    if n:
        raise PilotError(
            f"{url} already holds {n} session(s) of study {protocol.id!r}; use --fresh to start the "
            "pilot file over, or another --url"
        )
    enrollment.ensure_study(engine, protocol.id, protocol.title, list(protocol.conditions), now=now)
    if protocol.plan is not None:  # the report's confirmatory section follows the plan
        from study.plan import ensure_plan
        from study.protocols import read_protocol_file

        ensure_plan(engine, protocol, read_protocol_file(protocol.path), now=now)
    return engine


def pilot_synchronous(allow_live: bool) -> str:
    """SQLite `synchronous` of the pilot's writes: NORMAL on a file of simulated participants only
    (see the module docstring), FULL when the pilot may write into a live database."""
    return "FULL" if allow_live else "NORMAL"


def _refuse_real(url_or_engine: Any, allow_live: bool) -> None:
    engine = init_db(url_or_engine) if isinstance(url_or_engine, str) else url_or_engine
    real = [s.code for s in study_sessions.list_sessions(engine) if not s.simulated]
    if real and not allow_live:
        raise PilotError(
            f"the database holds {len(real)} real participant(s) (e.g. {real[0]!r}): it looks like a live "
            "study database; a pilot writes into it only with --allow-live"
        )


def default_resources(protocol: Any, code: str) -> Any:
    """The real resources, as the app loads them (`study.models.load_resources`); robot models of
    `code` are trained first if missing (retrying with the next training seed when one fails)."""
    if protocol.domain == "robot" and not models.robot_models_ready(code):
        problems = []
        for s in ROBOT_TRAINING_SEEDS:
            try:
                models.prepare_robot_models(code, seed=s)
                break
            except ValueError as exc:
                problems.append(f"seed {s}: {exc}")
        else:
            raise RuntimeError(f"robot models of {code} could not be trained: {'; '.join(problems)}")
    return models.load_resources(protocol, code)


def _session(db: Any, protocol_id: str, code: str, token: str, seed: np.random.SeedSequence,
             params: ParticipantParams, load: Optional[ResourcesFor],
             clock: Optional[Clock] = None) -> tuple[str, dict[str, Any], Optional[str]]:
    """Run one registered participant's session to the end: (code, its summary, failure or None).
    `db` is an engine or a URL (a worker process opens its own engine)."""
    person = SimulatedParticipant(params, seed)
    try:
        protocol = load_protocol(protocol_id)
        kw = {} if clock is None else {"clock": clock}
        eng = SessionEngine.open(db, token, resources=(load or default_resources)(protocol, code), **kw)
        person.run(eng)
        return code, person.summary(), None
    except Exception as exc:  # one broken session must not lose the others; the caller logs it
        return code, person.summary(), f"{type(exc).__name__}: {exc}"


def _session_job(args: tuple) -> tuple[str, dict[str, Any], Optional[str]]:
    """`_session` in a worker process (its own database engine, default resources)."""
    url, synchronous, *rest = args
    engine = make_engine(url, synchronous=synchronous)
    try:
        return _session(engine, *rest, None)
    finally:
        engine.dispose()


def run_pilot(
    protocol_id: str,
    participants: int,
    seed: int,
    db_url: Optional[str] = None,
    params: Optional[ParticipantParams] = None,
    *,
    resources: Optional[ResourcesFor] = None,
    allow_live: bool = False,
    fresh: bool = False,
    workers: int = 1,
    progress: Optional[Progress] = None,
    clock: Optional[Clock] = None,
) -> PilotResult:
    """Register `participants` simulated participants of `protocol_id` (in order, so the database
    layer counterbalances them), then run each session to the end through the session engine.

    `workers` > 1 runs sessions in that many processes (spawned; default resources only, each
    process loads the cached models). A participant whose session fails is withdrawn (kept,
    excluded from analysis) with an error event, and listed in `PilotResult.failures`.
    `clock` (one process only): the sessions' clock, e.g. a fake one for exact timestamps; default
    the real UTC time. Registration and the pilot's own events are stamped with it too.
    """
    try:
        protocol = load_protocol(protocol_id)
    except ValueError as exc:
        raise PilotError(str(exc)) from None
    for name, value, low in (("number of participants", participants, 1), ("seed", seed, 0), ("number of workers", workers, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise PilotError(f"the {name} must be an integer >= {low}, got {value!r}")
    if workers > 1 and (resources is not None or clock is not None):
        raise PilotError("injected resources or clocks run in one process; use workers=1")
    params = params or ParticipantParams()
    url = db_url or pilot_db_url(protocol.id, seed)
    now = clock or utcnow
    engine = _prepare_db(url, protocol, allow_live, fresh, now())
    result = PilotResult(protocol.id, url, seed, [], 0.0)
    t0 = time.perf_counter()
    try:
        jobs = []
        for i, child in enumerate(np.random.SeedSequence([seed, zlib.crc32(protocol.id.encode())]).spawn(participants)):
            code = participant_code(protocol.id, seed, i)
            db_seed = int(child.generate_state(1)[0] & 0x7FFFFFFF)
            reg = enrollment.register_participant(engine, code, protocol.id, seed=db_seed, simulated=True, now=now())
            result.codes.append(code)
            result.participants[code] = {"condition_order": list(reg.condition_order)}
            jobs.append((reg, child.spawn(1)[0]))
        runs = _run_all(engine, url, protocol, jobs, params, resources, workers, clock, pilot_synchronous(allow_live))
        for done, (code, summary, failure) in enumerate(runs, 1):
            result.participants[code].update(summary)
            if failure is not None:
                result.failures[code] = failure
                sid = next(reg.session_id for reg, _ in jobs if reg.code == code)
                event_log.log_event(engine, "error", f"pilot: {failure}", session_id=sid, payload={"reason": "pilot"}, now=now())
                enrollment.withdraw_participant(engine, code, now=now())
            if progress is not None:
                progress(done, participants, code)
    finally:
        result.seconds = time.perf_counter() - t0
        engine.dispose()
    return result


def _run_all(engine: Any, url: str, protocol: Any, jobs: list, params: ParticipantParams,
             resources: Optional[ResourcesFor], workers: int, clock: Optional[Clock] = None,
             synchronous: str = "FULL"):
    """Yield (code, summary, failure) per session: in order in this process, or as workers finish."""
    if workers == 1:
        for reg, seq in jobs:
            yield _session(engine, protocol.id, reg.code, reg.token, seq, params, resources, clock)
        return
    if protocol.domain != "robot":
        default_resources(protocol, jobs[0][0].code)  # train/cache the shared driving model once, first
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = [pool.submit(_session_job, (url, synchronous, protocol.id, reg.code, reg.token, seq, params))
                   for reg, seq in jobs]
        for f in as_completed(futures):
            yield f.result()
