"""Active preference learning baseline (APReL-style): belief, acquisition, queries, simulated users.

Public API: `SoftmaxUser`, `SamplingBelief`, `select_query`, `best_trajectory` (docs/aprel.md).
Imports only numpy, scipy and the standard library.
"""

from aprel_baseline.acquisition import ACQUISITIONS, best_trajectory, query_scores, select_query
from aprel_baseline.belief import Answer, SamplingBelief
from aprel_baseline.user_model import SoftmaxUser

__all__ = [
    "ACQUISITIONS",
    "Answer",
    "SamplingBelief",
    "SoftmaxUser",
    "best_trajectory",
    "query_scores",
    "select_query",
]
