"""Questionnaires as data: instrument definitions, validation and scoring.

The instrument lives in `surveys/instrument.yaml`; this package imports only the standard
library and PyYAML, and knows nothing of the app or the database. See docs/surveys.md.
"""

from surveys.instrument import (
    DEFAULT_PATH,
    Instrument,
    InstrumentError,
    Item,
    Question,
    Scale,
    load_instrument,
)
from surveys.scoring import score, scored_value, validate_answers

__all__ = [
    "DEFAULT_PATH",
    "Instrument",
    "InstrumentError",
    "Item",
    "Question",
    "Scale",
    "load_instrument",
    "score",
    "scored_value",
    "validate_answers",
]
