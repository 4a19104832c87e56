"""The headless session engine shared by the study app and the simulated participants.

See docs/engine.md. Entry point: `SessionEngine.open(db_url_or_engine, token, resources=...)`.
The planner (`study.engine.planner.plan`) maps (session state, protocol, now) to the step; the
database (`db.study_sessions`, `db.recording`, `db.values`) owns the session's data and its rules.
"""

from db.values import Attempt, Outcome
from study.engine.errors import EngineError
from study.engine.resources import DrivingResources, LoadedModel, Resources, ResourcesFor, RobotResources
from study.engine.session import SessionEngine
from study.engine.steps import AttemptResult, Query, Step, TargetView

__all__ = [
    "Attempt", "AttemptResult", "DrivingResources", "EngineError", "LoadedModel", "Outcome", "Query",
    "Resources", "ResourcesFor", "RobotResources", "SessionEngine", "Step", "TargetView",
]
