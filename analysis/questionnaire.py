"""Survey scale scores, item matrices for Cronbach's alpha, and stated preferences."""

from __future__ import annotations

from dataclasses import dataclass, field

import pandas as pd

from surveys import Instrument, Scale, scored_value


@dataclass
class ScaleData:
    """Scale scores per (session, method) and the reverse-scored item matrix of each scale."""

    scales: list[Scale]
    scores: pd.DataFrame  # session_id, method, scale, value
    items: dict[str, pd.DataFrame]  # scale id -> rows (session_id, method), columns = item ids
    notes: list[str] = field(default_factory=list)


def scale_data(
    answers: pd.DataFrame, instrument: Instrument, study_id: str, session_ids: list[int]
) -> ScaleData:
    """Score the Likert answers of `session_ids` (method 'final' excluded) with `instrument`."""
    notes: list[str] = []
    rows = answers[answers["session_id"].isin(session_ids) & (answers["method"] != "final")]
    known = instrument.items
    unknown = sorted(set(rows["item_id"]) - set(known))
    if unknown:
        notes.append(
            f"{len(unknown)} item id(s) not in the instrument were ignored: {', '.join(unknown)}"
        )
    rows = rows[rows["item_id"].isin(known)].copy()
    rows["scored"] = [
        scored_value(known[i].reverse, int(v)) for i, v in zip(rows["item_id"], rows["value"])
    ]
    if study_id in instrument.studies:
        scales = instrument.scales_for(study_id)
    else:
        asked = {known[i].scale for i in rows["item_id"]}
        scales = [s for s in instrument.scales.values() if s.id in asked]
    wide = rows.pivot_table(
        index=["session_id", "method"], columns="item_id", values="scored", aggfunc="first"
    )
    score_rows, matrices = [], {}
    for scale in scales:
        ids = [i.id for i in scale.items]
        matrix = wide.reindex(columns=ids)
        answered = matrix.notna().any(axis=1)
        matrix = matrix[answered]
        complete = matrix.notna().all(axis=1)
        if (~complete).any():
            notes.append(
                f"scale {scale.label}: {int((~complete).sum())} questionnaire(s) with missing "
                "items left out of the scale score and alpha"
            )
        matrix = matrix[complete]
        matrices[scale.id] = matrix
        for (session_id, method), mean in matrix.mean(axis=1).items():
            score_rows.append((session_id, method, scale.id, float(mean)))
    scores = pd.DataFrame(score_rows, columns=["session_id", "method", "scale", "value"])
    return ScaleData(scales, scores, matrices, notes)


def preference_counts(
    open_answers: pd.DataFrame, question_id: str, session_ids: list[int], methods: list[str]
) -> pd.DataFrame:
    """How many included participants named each method (and any other answer) as preferred."""
    rows = open_answers[
        open_answers["session_id"].isin(session_ids)
        & (open_answers["method"] == "final")
        & (open_answers["question_id"] == question_id)
    ]
    counts = rows["text"].astype(str).str.strip().value_counts()
    order = methods + sorted(set(counts.index) - set(methods))
    return pd.DataFrame(
        {"choice": order, "count": [int(counts.get(c, 0)) for c in order]}
    )


def comment_counts(open_answers: pd.DataFrame, session_ids: list[int], exclude: str) -> pd.DataFrame:
    """Number of non-empty free-text answers per method (the preference question excluded)."""
    rows = open_answers[
        open_answers["session_id"].isin(session_ids) & (open_answers["question_id"] != exclude)
    ]
    rows = rows[rows["text"].astype(str).str.strip() != ""]
    counts = rows.groupby("method").size()
    return pd.DataFrame({"method": list(counts.index), "comments": [int(c) for c in counts]})
