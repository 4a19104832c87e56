"""The headless session engine shared by the study app and the simulated participants.

See docs/engine.md. Entry point: `SessionEngine.open(db_url_or_engine, token)`.
"""

from study.engine.errors import EngineError
from study.engine.resources import DrivingResources, LoadedModel, RobotResources
from study.engine.session import SessionEngine
from study.engine.steps import AttemptResult, AttemptView, Query, Step, TargetView, TaskOutcome

__all__ = [
    "AttemptResult", "AttemptView", "DrivingResources", "EngineError", "LoadedModel", "Query",
    "RobotResources", "SessionEngine", "Step", "TargetView", "TaskOutcome",
]
