"""The confirmatory part of a study section: the registered analysis plan, tested exactly as
planned, and every deviation from it.

Reads the `analysis_plans` and `plan_amendments` tables (`db.models.RegisteredPlan`, written by
`pecan-study plan`); knows nothing of protocols. For each planned hypothesis: the planned test
(two-tailed paired t or Wilcoxon signed-rank, whatever `analysis/primary_tests.toml` declares
for the measure), the planned correction over the hypotheses (Holm as R's `p.adjust`, Bonferroni
min(1, k p), or none), and the verdict: supported when the corrected p < alpha and the mean
difference has the predicted sign. Deviations: the plan not frozen before the data, amendments
(dated, with reason and the fields changed), analysed n below (or above) the planned n, excluded
participants, and hypotheses that could not be tested.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
import pandas as pd

from analysis.document import Document, Heading, Notice, Paragraph, Table
from analysis.formatting import DASH, num, pval
from analysis.paired import Comparison
from analysis.stats import holm

PLAN_COLUMNS = ("Hypothesis", "Dependent variable", "Predicted", "Planned test", "n pairs",
                "Mean diff [95 % CI]", "Statistic", "p", "p corrected", "Result")
EXPLORATORY_TEXT = (
    "Everything below this point is exploratory (not in the registered plan): the declared "
    "primary tests of the other measures and their Holm family, effect sizes, mixed and count "
    "models, carry-over and first-period analyses, scales and preferences. Their p-values "
    "describe the data; they do not test the plan's hypotheses."
)


@dataclass(frozen=True)
class PlanTest:
    """One planned hypothesis tested: the planned test's statistic and p, the corrected p."""

    id: str
    dv: str
    lower: str
    higher: str
    test: str
    comparison: Optional[Comparison]
    p: float
    statistic: str
    why: Optional[str]  # not computable: why
    p_corrected: float = math.nan


def _json(value: Any) -> Any:
    if isinstance(value, str):
        try:
            return json.loads(value)
        except ValueError:
            return None
    return value


def study_plan(tables: Mapping[str, pd.DataFrame], study_id: str) -> Optional[pd.Series]:
    """The `analysis_plans` row of the study (plan as a dict), or None."""
    plans = tables.get("analysis_plans")
    if plans is None or plans.empty:
        return None
    rows = plans[plans["study_id"].astype(str) == study_id]
    if rows.empty:
        return None
    row = rows.iloc[0].copy()
    row["plan"] = _json(row["plan"])
    return row if isinstance(row["plan"], dict) else None


def _planned_test(h: Mapping[str, Any], comparison: Optional[Comparison]) -> PlanTest:
    base = dict(id=str(h["id"]), dv=str(h["dv"]), lower=str(h["lower"]), higher=str(h["higher"]),
                test=str(h["test"]), comparison=comparison)
    if comparison is None:
        return PlanTest(**base, p=math.nan, statistic=DASH,
                        why="no data for this dependent variable in the included sessions")
    if h["test"] == "wilcoxon":
        w = comparison.wilcoxon
        if w is None or not w.ok:
            return PlanTest(**base, p=math.nan, statistic=DASH,
                            why=w.message if w is not None else comparison.test.message)
        return PlanTest(**base, p=float(w.p), statistic=f"V = {num(w.statistic, 1)}", why=None)
    t = comparison.test
    if not t.ok:
        return PlanTest(**base, p=math.nan, statistic=DASH, why=t.message)
    return PlanTest(**base, p=float(t.p), statistic=f"t({t.dof}) = {num(t.t)}", why=None)


def corrected(p: Sequence[float], correction: str) -> np.ndarray:
    """The planned correction over the hypotheses' p-values (NaN: not computable, not counted)."""
    values = np.asarray(p, float)
    if correction == "holm":
        return holm(values)
    if correction == "bonferroni":
        k = int(np.isfinite(values).sum())
        return np.minimum(1.0, values * k)
    return values


def _result(t: PlanTest, alpha: float) -> str:
    if t.why is not None or not math.isfinite(t.p_corrected):
        return f"not testable: {t.why}" if t.why else "not testable"
    c = t.comparison
    assert c is not None
    diff = c.test.mean_diff if c.test.ok else math.nan
    predicted_negative = t.lower == c.method_a  # difference = method_a − method_b
    right_sign = (diff < 0) if predicted_negative else (diff > 0)
    if t.p_corrected < alpha and right_sign:
        return "supported"
    if t.p_corrected < alpha:
        return "not supported: significant in the opposite direction"
    return f"not supported (corrected p ≥ {num(alpha)})"


def plan_part(doc: Document, plan_row: pd.Series, comparisons: Mapping[str, Comparison],
              tables: Mapping[str, pd.DataFrame], study_id: str,
              counts: Optional[pd.Series]) -> None:
    """Append the confirmatory analysis and the deviations; `comparisons`: per DV name
    (`attempts`, `scale:<id>`, ...) its first − second comparison."""
    plan = plan_row["plan"]
    alpha = float(plan["alpha"])
    correction = str(plan["correction"])
    hypotheses = list(plan["hypotheses"])
    tests = [_planned_test(h, comparisons.get(str(h["dv"]))) for h in hypotheses]
    adj = corrected([t.p for t in tests], correction)
    tests = [PlanTest(**{**t.__dict__, "p_corrected": float(a)}) for t, a in zip(tests, adj)]
    frozen = plan_row.get("frozen_at")
    frozen_text = (f"frozen at the first enrollment, {_when(frozen)}" if _present(frozen)
                   else "NOT frozen: no participant has enrolled since it was registered")
    doc.add(Heading(3, "Confirmatory analysis (as registered)"))
    doc.add(Paragraph(
        f"Registered analysis plan, content hash {plan_row['plan_hash']} (registered "
        f"{_when(plan_row.get('registered_at'))}; {frozen_text}). The {len(hypotheses)} "
        f"hypotheses are tested exactly as planned: two-tailed paired tests, α = {num(alpha)}, "
        f"{_correction_text(correction)} over the hypotheses; a hypothesis is supported when its "
        "corrected p < α and the difference has the predicted sign."))
    names = {"t": "paired t", "wilcoxon": "Wilcoxon signed-rank"}
    rows = []
    for h, t in zip(hypotheses, tests):
        c = t.comparison
        diff = (f"{num(c.test.mean_diff)} [{num(c.test.ci_low)}, {num(c.test.ci_high)}]"
                if c is not None and c.test.ok else DASH)
        rows.append((
            f"{t.id}: {h.get('statement', '')}", t.dv, f"{t.lower} < {t.higher}", names[t.test],
            str(c.n_pairs) if c is not None else "0", diff, t.statistic,
            pval(t.p) if math.isfinite(t.p) else DASH,
            pval(t.p_corrected) if math.isfinite(t.p_corrected) else DASH, _result(t, alpha)))
    first = next((t.comparison for t in tests if t.comparison is not None), None)
    label = (f"difference = {first.method_a} − {first.method_b}" if first is not None
             else "difference = first − second method")
    doc.add(Table(PLAN_COLUMNS, tuple(rows), f"Confirmatory hypotheses ({label}); p corrected: "
                  f"{_correction_text(correction)} over the {len(hypotheses)} hypotheses"))
    _deviations(doc, plan, plan_row, tests, tables, study_id, counts)
    doc.add(Heading(3, "Exploratory analyses"), Paragraph(EXPLORATORY_TEXT))


def _deviations(doc: Document, plan: Mapping[str, Any], plan_row: pd.Series,
                tests: list[PlanTest], tables: Mapping[str, pd.DataFrame], study_id: str,
                counts: Optional[pd.Series]) -> None:
    items: list[str] = []
    if not _present(plan_row.get("frozen_at")):
        items.append("The plan was not frozen by an enrollment (no participant enrolled through "
                     "the platform since it was registered).")
    before = _enrolled_before(tables, study_id, plan_row.get("registered_at"))
    if before:
        items.append(f"The plan was registered {_when(plan_row.get('registered_at'))}, after "
                     f"{before[0]} session(s) of this study had been enrolled (the first "
                     f"{before[1]}): it was not fixed before the data.")
    planned = int(plan["sample_size"]["planned"])
    analysed = [t.comparison.n_pairs for t in tests if t.comparison is not None]
    n = max(analysed) if analysed else 0
    if n != planned:
        items.append(f"Sample size: {n} participant(s) analysed with both methods, "
                     f"{'fewer' if n < planned else 'more'} than the {planned} planned.")
    if counts is not None:
        withdrawn, incomplete = int(counts.get("withdrawn", 0)), int(counts.get("incomplete", 0))
        if withdrawn or incomplete:
            items.append(f"Exclusions: {withdrawn} withdrawn and {incomplete} incomplete "
                         "session(s) left out (the plan's exclusion rules).")
        simulated = int(counts.get("simulated_included", 0))
        if simulated:
            items.append(f"{simulated} included session(s) are SIMULATED participants, not the "
                         "human sample the plan is for.")
    for t in tests:
        if t.why is not None:
            items.append(f"{t.id} could not be tested as planned: {t.why}.")
        elif t.comparison is not None and t.comparison.n_unpaired:
            items.append(f"{t.id}: {t.comparison.n_unpaired} participant(s) without both methods "
                         "left out of the paired test.")
    amendments = tables.get("plan_amendments")
    if amendments is not None and not amendments.empty:
        mine = amendments[amendments["study_id"].astype(str) == study_id]
        for a in mine.sort_values("amended_at", kind="stable").itertuples():
            changes = _json(a.changes) or []
            items.append(f"Amendment of {_when(a.amended_at)}: {a.reason} (changed: "
                         f"{', '.join(map(str, changes)) or DASH}; plan hash {a.old_plan_hash[:12]}"
                         f"… → {a.new_plan_hash[:12]}…).")
    doc.add(Heading(4, "Deviations from the plan"))
    if not items:
        doc.add(Paragraph("None: the plan was frozen before the data, not amended, the planned "
                          "number of participants was analysed and no session was excluded."))
        return
    doc.add(*[Notice(x) for x in items])


def _enrolled_before(tables: Mapping[str, pd.DataFrame], study_id: str,
                     registered: Any) -> Optional[tuple[int, str]]:
    """(sessions created before the plan was registered, the first one's time), or None."""
    sessions = tables.get("sessions")
    if sessions is None or sessions.empty or not _present(registered):
        return None
    mine = sessions[sessions["study_id"].astype(str) == study_id]
    created = pd.to_datetime(mine["created_at"], utc=True, errors="coerce").dropna()
    early = created[created < _stamp(registered)]
    return (len(early), _when(early.min())) if len(early) else None


def _stamp(value: Any) -> pd.Timestamp:
    stamp = pd.Timestamp(value)
    return stamp.tz_localize("UTC") if stamp.tzinfo is None else stamp.tz_convert("UTC")


def _present(value: Any) -> bool:
    return value is not None and not (isinstance(value, float) and math.isnan(value)) and not (
        value is pd.NaT) and str(value) not in ("", "NaT", "None")


def _when(value: Any) -> str:
    if not _present(value):
        return DASH
    return f"{_stamp(value):%Y-%m-%d %H:%M} UTC"


def _correction_text(correction: str) -> str:
    return {"holm": "Holm's correction", "bonferroni": "Bonferroni's correction"}.get(
        correction, "no correction")


def pilot_comparisons(db_url: str, study_id: str, methods: Sequence[str],
                      instrument_path: Optional[str] = None) -> dict[str, Comparison]:
    """Per DV name (`attempts`, ..., `scale:<id>`) the first − second paired comparison of a
    pilot database's included sessions of `study_id`, computed as the report computes it (so a
    plan's pilot d_z and CI can be checked against the data they came from)."""
    from analysis.dvs import DVS, participant_dvs
    from analysis.paired import compare_methods
    from analysis.questionnaire import scale_data
    from analysis.selection import select_sessions
    from analysis.tables import load_tables
    from surveys import load_instrument

    tables = load_tables(db_url)
    ids = [int(s) for s in select_sessions(tables).study_sessions(study_id)["session_id"]]
    if not ids:
        raise ValueError(f"the pilot database has no included session of study {study_id!r}")
    out: dict[str, Comparison] = {}
    dvs = participant_dvs(tables, ids)
    for column, _ in DVS:
        if dvs.values.empty or dvs.values[column].notna().sum() == 0:
            continue
        long = dvs.values[["session_id", "method", column]].rename(columns={column: "value"})
        out[column] = compare_methods(long, list(methods))[1][0]
    data = scale_data(tables["questionnaire_answers"], load_instrument(instrument_path),
                      study_id, ids)
    for scale in data.scales:
        scores = data.scores[data.scores["scale"] == scale.id] if not data.scores.empty else None
        if scores is not None and not scores.empty:
            out[f"scale:{scale.id}"] = compare_methods(scores, list(methods))[1][0]
    return out
