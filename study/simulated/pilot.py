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
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from study.simulated.params import ParticipantParams

ResourcesFor = Callable[[Any, str], Any]  # (protocol, participant code) -> engine resources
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
    from db.session import parse_url

    u = parse_url(url)
    if u.drivername.startswith("sqlite"):
        return "sqlite:" + (str(Path(u.database).resolve()) if u.database and u.database != ":memory:" else ":memory:")
    return u.render_as_string(hide_password=False)


def check_not_live(url: str, allow_live: bool) -> None:
    """PilotError if `url` is the live study database (env PECAN_STUDY_DB_URL or the default)."""
    from db.session import default_url

    try:
        same = _identity(url) == _identity(default_url())
    except ValueError as exc:
        raise PilotError(str(exc)) from None
    if same and not allow_live:
        raise PilotError(
            f"{url} is the live study database (PECAN_STUDY_DB_URL / default); a pilot writes "
            "simulated participants into it only with --allow-live"
        )


def _prepare_db(url: str, protocol: Any, allow_live: bool, fresh: bool) -> Any:
    """Create/upgrade the database; refuse one with real participants or this study's sessions."""
    from db import repository as repo
    from db.session import init_db, parse_url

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
    engine = init_db(url)
    _refuse_real(engine, allow_live)
    n = len(repo.list_sessions(engine, protocol.id))
    if n:
        raise PilotError(
            f"{url} already holds {n} session(s) of study {protocol.id!r}; use --fresh to start the "
            "pilot file over, or another --db"
        )
    repo.ensure_study(engine, protocol.id, protocol.title, list(protocol.conditions))
    return engine


def _refuse_real(url_or_engine: Any, allow_live: bool) -> None:
    from db import repository as repo
    from db.session import init_db

    engine = init_db(url_or_engine) if isinstance(url_or_engine, str) else url_or_engine
    real = [s.participant.code for s in repo.list_sessions(engine) if not s.simulated]
    if real and not allow_live:
        raise PilotError(
            f"the database holds {len(real)} real participant(s) (e.g. {real[0]!r}): it looks like a live "
            "study database; a pilot writes into it only with --allow-live"
        )


def default_resources(protocol: Any, code: str) -> Any:
    """The real resources, as the app loads them (`study.models_store`); robot models of `code` are
    trained first if missing (retrying with the next training seed when one fails)."""
    import os

    from study import models_store

    fake = os.environ.get("PECAN_STUDY_FAKE_MODELS") == "1"  # models_store then serves its fakes
    if protocol.domain == "robot" and not fake and not models_store.robot_models_ready(code):
        problems = []
        for s in ROBOT_TRAINING_SEEDS:
            try:
                models_store.prepare_robot_models(code, seed=s)
                break
            except ValueError as exc:
                problems.append(f"seed {s}: {exc}")
        else:
            raise RuntimeError(f"robot models of {code} could not be trained: {'; '.join(problems)}")
    return models_store.load_resources(protocol, code)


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
    progress: Optional[Progress] = None,
) -> PilotResult:
    """Register `participants` simulated participants of `protocol_id` and run each session to the
    end through the session engine. A participant whose session fails is withdrawn (kept, excluded
    from analysis) with an error event, and listed in `PilotResult.failures`."""
    from db import repository as repo
    from study.engine import SessionEngine
    from study.protocols import load_protocol
    from study.simulated.participant import SimulatedParticipant

    try:
        protocol = load_protocol(protocol_id)
    except ValueError as exc:
        raise PilotError(str(exc)) from None
    if isinstance(participants, bool) or not isinstance(participants, int) or participants < 1:
        raise PilotError(f"the number of participants must be an integer >= 1, got {participants!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise PilotError(f"the seed must be an integer >= 0, got {seed!r}")
    params = params or ParticipantParams()
    url = db_url or pilot_db_url(protocol.id, seed)
    engine = _prepare_db(url, protocol, allow_live, fresh)
    load = resources or default_resources
    result = PilotResult(protocol.id, url, seed, [], 0.0)
    t0 = time.perf_counter()
    try:
        for i, child in enumerate(np.random.SeedSequence([seed, zlib.crc32(protocol.id.encode())]).spawn(participants)):
            code = participant_code(protocol.id, seed, i)
            db_seed = int(child.generate_state(1)[0] & 0x7FFFFFFF)
            reg = repo.register_participant(engine, code, protocol.id, seed=db_seed, simulated=True)
            result.codes.append(code)
            person = SimulatedParticipant(params, child.spawn(1)[0])
            try:
                eng = SessionEngine.open(engine, reg.token, resources=load(protocol, code))
                person.run(eng)
                result.participants[code] = {"condition_order": reg.condition_order, **person.summary()}
            except Exception as exc:  # one broken session must not lose the others; it is logged
                result.failures[code] = f"{type(exc).__name__}: {exc}"
                repo.log_event(engine, "error", f"pilot: {exc}", session_id=reg.session_id, payload={"reason": "pilot"})
                repo.withdraw_participant(engine, code)
            if progress is not None:
                progress(i + 1, participants, code)
    finally:
        result.seconds = time.perf_counter() - t0
        engine.dispose()
    return result
