"""The report section of one user study: DVs, survey scales, models, preferences, with figures.

The family of tests for Holm's correction is every paired comparison of the study's task measures
and questionnaire scales (one family per study); the primary test of each measure is the one
declared in `analysis/primary_tests.toml` (`analysis.paired.TEST_RULE`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Optional, Protocol

import pandas as pd

from analysis.crossover import (
    Effect,
    FirstPeriodResult,
    MixedModelResult,
    attempts_gee,
    carryover_agreement,
    crossover_mixed_model,
    first_period_comparison,
)
from analysis.counts import (
    attempts_negbin,
    attempts_survival,
    censored_worst_rank,
    poisson_dispersion,
    success_gee,
)
from analysis.document import Document, Figure, Heading, Notice, Paragraph, Table
from analysis.dvs import DVS, ParticipantDVs, participant_dvs
from analysis.figures import PairedPanel, paired_figure
from analysis.formatting import DASH, NOT_COMPUTABLE, mean_se, num, pval
from analysis.paired import (
    TEST_RULE,
    TESTS,
    Comparison,
    Descriptive,
    adjust_family,
    compare_methods,
    declared_primary_tests,
    primary_for,
    wide_values,
)
from analysis.plan_section import plan_part, study_plan
from analysis.questionnaire import comment_counts, preference_counts, scale_data
from analysis.stats import cronbach_alpha
from surveys import Instrument

STARS = "* p < .05, ** p < .01, *** p < .001 (declared primary paired test, Holm-adjusted)"
TEST_COLUMNS = (
    "Measure", "Difference", "n pairs", "Mean diff [95 % CI]", "t(df)", "p (t)", "Wilcoxon V",
    "p (Wilcoxon)", "Primary test (declared)", "p Holm (primary)", "Note",
)
EFFECT_COLUMNS = (
    "Measure", "Difference", "d_z [95 % CI]", "n for 80 % power at d_z",
    "n for 80 % power at the CI bound nearer 0",
)
MODEL_COLUMNS = (
    "Measure", "Method effect [95 % CI]", "t(df), p", "Period effect (2 − 1) [95 % CI]",
    "t(df), p", "Method × period (sequence) [95 % CI]", "t(df), p", "Participants", "Note",
)


CARRY_COLUMNS = (
    "Measure", "Method × period (sequence) [95 % CI]; t(df), p", "Reading",
    "First period only: difference [95 % CI]", "Welch t(df), p", "n per method (period 1)",
    "Crossover method effect; t(df), p",
)
CARRYOVER_TEXT = (
    "Carry-over. In a two-sequence crossover (half the participants use the methods in one "
    "order, half in the other) the method × period interaction is the sequence contrast: it "
    "compares the two order groups' means over both periods, so it is estimated between "
    "participants (df near n − 2), it cannot tell carry-over (an effect of the first method that "
    "lasts into the second period) from a difference between the two groups of people, and its "
    "test has little power. Beside it, each measure is also compared on the first period alone "
    "(each participant's first method, between participants), which no carry-over can reach but "
    "which has half the observations and between-participant variance. The crossover method "
    "effect is the primary model estimate; a sentence below names every measure where the two "
    "disagree."
)


def _why(message: str | None) -> str:
    return f"{NOT_COMPUTABLE}: {message}"


COMPONENT_PREFIX = "style_error_"  # DVs that are components of another DV (analysis.dvs.DVS)


@dataclass
class _Measure:
    """One measure: its label, axis label, descriptives, comparisons and per-participant values."""

    label: str
    axis: str
    desc: list[Descriptive]
    comps: list[Comparison]
    wide: pd.DataFrame
    long: pd.DataFrame
    likert: bool = False
    extra: tuple[str, ...] = ()
    key: str = ""
    dv: str = ""  # the DV name a registered plan uses: the DV column, or scale:<id>


@dataclass
class _Measures:
    """A set of measures of one part of the section (task performance or scales)."""

    methods: list[str]
    primary: dict[str, str]  # declared primary test per measure key
    items: list[_Measure] = field(default_factory=list)

    def add(self, key: str, label: str, long: pd.DataFrame, axis: str, likert: bool = False,
            extra: tuple[str, ...] = (), dv: str = "") -> None:
        """Describe and compare one measure (`key`: its DV column or 'scale'; `long`:
        session_id, method, value[, period]) with its declared primary test."""
        desc, comps = compare_methods(long, self.methods, primary=primary_for(key, self.primary))
        self.items.append(_Measure(label, axis, desc, comps, wide_values(long), long, likert, extra,
                                   key, dv or key))


def _test_row(label: str, c: Comparison) -> tuple[str, ...]:
    t, w = c.test, c.wilcoxon
    head = (label, f"{c.method_a} − {c.method_b}", str(c.n_pairs))
    notes = []
    if c.n_unpaired:
        notes.append(f"{c.n_unpaired} participant(s) without both methods left out")
    if not t.ok and (w is None or not w.ok):
        return (*head, DASH, DASH, DASH, DASH, DASH, TESTS[c.primary], DASH,
                "; ".join([_why(t.message)] + notes))
    if w is not None and w.ok and not w.exact:
        extras = ", ".join(x for x in (
            f"{w.zeros} zero difference(s) dropped" if w.zeros else "", "ties" if w.ties else ""
        ) if x)
        notes.append("Wilcoxon: normal approximation" + (f" ({extras})" if extras else ""))
    if not t.ok:
        notes.append(f"t-test {_why(t.message)}")
    if w is not None and not w.ok:
        notes.append(f"Wilcoxon {_why(w.message)}")
    primary = TESTS[c.primary]
    return (
        *head,
        f"{num(t.mean_diff)} [{num(t.ci_low)}, {num(t.ci_high)}]" if t.ok else DASH,
        f"t({t.dof}) = {num(t.t)}" if t.ok else DASH,
        pval(t.p) if t.ok else DASH,
        num(w.statistic, 1) if w is not None and w.ok else DASH,
        pval(w.p) if w is not None and w.ok else DASH,
        primary,
        pval(c.p_holm) if math.isfinite(c.p_holm) else DASH,
        "; ".join(notes),
    )


def _effect_row(label: str, c: Comparison) -> tuple[str, ...]:
    dz = c.dz
    cell = f"{num(dz.dz)} [{num(dz.ci_low)}, {num(dz.ci_high)}]" if dz is not None and dz.ok else (
        _why(dz.message if dz is not None else c.test.message))
    at_est = str(c.power.n_required) if c.power.ok else _why(c.power.message)
    b = c.power_bound
    at_bound = (f"{b.n_required} (d_z = {num(b.cohen_dz)})" if b is not None and b.ok
                else _why(b.message) if b is not None else DASH)
    return (label, f"{c.method_a} − {c.method_b}", cell, at_est, at_bound)


def _effect_text(e: Effect | None, ratio: bool = False) -> tuple[str, str]:
    if e is None:
        return (DASH, DASH)
    if ratio:
        return (f"{num(math.exp(e.estimate))} [{num(math.exp(e.ci_low))}, {num(math.exp(e.ci_high))}]",
                pval(e.p))
    return (f"{num(e.estimate)} [{num(e.ci_low)}, {num(e.ci_high)}]", _t_text(e))


def _t_text(e: Effect) -> str:
    """'t(9.6) = -3.93, p = 0.003' (Satterthwaite df, one decimal), or 'z = ..., p = ...'."""
    p = pval(e.p)
    p = p if p.startswith("<") else f"= {p}"
    stat = "z" if math.isinf(e.df) else f"t({num(e.df, 1)})"
    return f"{stat} = {num(e.z)}, p {p}"


def _participant_periods(long: pd.DataFrame, periods: pd.DataFrame) -> pd.DataFrame:
    data = long.merge(periods, on=["session_id", "method"], how="left", suffixes=("_x", ""))
    return data.rename(columns={"session_id": "participant"})


def _model_rows(measures: list[_Measure], methods: list[str], periods: pd.DataFrame
                ) -> tuple[list[tuple[str, ...]], list[tuple[str, ...]], list[str]]:
    """(mixed-model rows, carry-over / first-period rows, disagreement sentences) per measure."""
    rows: list[tuple[str, ...]] = []
    carry: list[tuple[str, ...]] = []
    sentences: list[str] = []
    if len(methods) != 2:
        return rows, carry, sentences
    for m in measures:
        data = _participant_periods(m.long[["session_id", "method", "value"]], periods)
        r = crossover_mixed_model(data, methods[0], methods[1])
        early = first_period_comparison(data, methods[0], methods[1])
        carry.append(_carry_row(m.label, r, early))
        agreement = carryover_agreement(r, early)
        if agreement:
            sentences.append(f"{m.label}: {agreement}")
        if not r.ok:
            rows.append((m.label, _why(r.message), DASH, DASH, DASH, DASH, DASH,
                         str(r.n_participants), ""))
            continue
        note = ("singular fit (lme4's isSingular(): σ_participant / σ < 1e-4): participant "
                "variance estimated at 0, the estimates are ordinary least squares") if r.singular else ""
        if m.key == "success":
            note = "; ".join(filter(None, (
                "a proportion of few targets in a linear model (approximate): the binomial "
                "model of per-target success below models it as binary", note)))
        rows.append((m.label, *_effect_text(r.method), *_effect_text(r.period),
                     *_effect_text(r.interaction), str(r.n_participants), note))
    return rows, carry, sentences


def _carry_row(label: str, r: MixedModelResult, early: FirstPeriodResult) -> tuple[str, ...]:
    """Measure | sequence term | reading | first-period diff [CI] | Welch t(df), p | n | crossover."""
    if r.ok and r.interaction is not None:
        seq = r.interaction
        sequence = f"{num(seq.estimate)} [{num(seq.ci_low)}, {num(seq.ci_high)}]; {_t_text(seq)}"
        reading = (f"possible carry-over (or sequence-group difference): the crossover method "
                   "effect may be biased; read the first-period comparison" if seq.p < 0.05 else
                   "no evidence of carry-over (a between-participant test with little power: "
                   "not proof of its absence)")
        crossover = f"{num(r.method.estimate)}; {_t_text(r.method)}"
    else:
        sequence, reading, crossover = _why(r.message), DASH, DASH
    if early.ok:
        diff = f"{num(early.diff)} [{num(early.ci_low)}, {num(early.ci_high)}]"
        p = pval(early.p)
        welch = f"t({num(early.df, 1)}) = {num(early.t)}, p {p if p.startswith('<') else '= ' + p}"
    else:
        diff, welch = _why(early.message), DASH
    return (label, sequence, reading, diff, welch, f"{early.n_first}, {early.n_second}", crossover)


def _figure_panels(measures: list[_Measure], adjusted: dict[int, Comparison]) -> list[PairedPanel]:
    panels = []
    for m in measures:
        index = {d.method: k for k, d in enumerate(m.desc)}
        pairs = []
        for c in m.comps:
            c = adjusted[id(c)]
            if math.isfinite(c.p_holm) and c.p_holm < 0.05:
                pairs.append((index[c.method_a], index[c.method_b], c.p_holm))
        methods = [d.method for d in m.desc]
        panels.append(PairedPanel(
            title=m.label, ylabel=m.axis, labels=methods,
            values=[m.wide[k].tolist() if k in m.wide else [] for k in methods],
            participants=[str(i) for i in m.wide.index],
            means=[d.mean for d in m.desc], ci=[d.ci95 for d in m.desc],
            pairs=pairs, likert=m.likert,
        ))
    return panels


class StudyDomainLike(Protocol):
    """What the report reads of a study's domain (`study.domain.StudyDomain` has it): per style
    dimension its short name and unit, and the unit of the task error (None: no task error)."""

    dims: Sequence[Any]  # each with `.short` (e.g. "max speed") and `.unit` (e.g. "km/h")
    task_error_unit: Optional[str]


def _units(domain: Optional[StudyDomainLike]) -> tuple[list[tuple[str, str]], dict[str, Optional[str]]]:
    """(per dimension (short name, unit); unit per error column), from the study's domain (no
    units without one)."""
    if domain is None:
        return [], {"style_error": None, "task_error": None}
    dims = [(str(d.short), str(d.unit)) for d in domain.dims]
    style = " & ".join(u for _, u in dims) + (", Euclidean" if len(dims) > 1 else "")
    return dims, {"style_error": style or None, "task_error": domain.task_error_unit}


def _dv_measures(domain: Optional[StudyDomainLike], dvs: ParticipantDVs, methods: list[str],
                 primary: dict[str, str]) -> _Measures:
    measures = _Measures(methods, primary)
    dims, units = _units(domain)
    for column, label in DVS:
        values = dvs.values[["session_id", "method", column]].rename(columns={column: "value"})
        if values["value"].notna().sum() == 0:
            continue  # not measured in this study (e.g. task error in driving)
        if column == "sim_attempts" and not dvs.any_previews:
            continue
        if column.startswith("style_error_"):
            if dvs.values["style_error_2"].notna().sum() == 0 or len(dims) < 2:
                continue  # one style dimension (or no domain): the combined error says it all
            name, unit = dims[int(column[-1]) - 1]
            label, axis = f"Style error, {name} (last attempt) ({unit})", f"|{name} error| ({unit})"
        elif column in units:
            unit = units[column]
            label = f"{label} ({unit})" if unit else label
            axis = f"error ({unit})" if unit else "error"
        elif column == "success":
            axis = "targets reached (fraction)"
        else:
            axis = "real attempts per target" if column == "attempts" else "previews per target"
        measures.add(column, label, values, axis)
    return measures


def _alpha_cell(items: pd.DataFrame, method: str) -> str:
    rows = items[items.index.get_level_values("method") == method] if len(items) else items
    a = cronbach_alpha(rows)
    if not a.ok:
        return _why(a.message)
    return f"{num(a.alpha)} [{num(a.ci_low, 3)}, {num(a.ci_high, 3)}] (n = {a.n})"


def _scale_measures(doc: Document, study_id: str, tables: dict, sessions: list[int],
                    methods: list[str], instrument: Instrument,
                    primary: dict[str, str]) -> _Measures | None:
    data = scale_data(tables["questionnaire_answers"], instrument, study_id, sessions)
    doc.add(*[Notice(note) for note in data.notes])
    if data.scores.empty:
        doc.add(Notice("No complete questionnaire scales among the included sessions."))
        return None
    measures = _Measures(methods, primary)
    for scale in data.scales:
        scores = data.scores[data.scores["scale"] == scale.id]
        if scores.empty:
            continue
        alphas = tuple(_alpha_cell(data.items[scale.id], m) for m in methods)
        measures.add("scale", scale.label, scores, "score (1-7, 7 = strongly agree)",
                     likert=True, extra=(str(len(scale.items)), *alphas), dv=f"scale:{scale.id}")
    return measures


def _emit(doc: Document, measures: _Measures, adjusted: dict[int, Comparison], first: str,
          extra_columns: tuple[str, ...], caption: str, name: str, figure_caption: str,
          periods: pd.DataFrame, explain: bool = True) -> None:
    methods = measures.methods
    rows = []
    for m in measures.items:
        by = {d.method: d for d in m.desc}
        cells = [mean_se(by[x].mean, by[x].se) if x in by else DASH for x in methods]
        counts = ", ".join(str(by[x].n) if x in by else "0" for x in methods)
        rows.append((m.label, *cells, counts, *m.extra))
    columns = (first, *[f"{x} M (SE)" for x in methods], "n per method", *extra_columns)
    comps = [(m.label, adjusted[id(c)]) for m in measures.items for c in m.comps]
    doc.add(
        Table(columns, tuple(rows), caption),
        Table(TEST_COLUMNS, tuple(_test_row(label, c) for label, c in comps),
              "Paired tests (difference = first − second); the primary test is the one declared "
              "for the measure before the data, the other a sensitivity result; p Holm = the "
              "primary p Holm-adjusted over the study's family"),
        Table(EFFECT_COLUMNS, tuple(_effect_row(label, c) for label, c in comps),
              "Effect size d_z = mean(d) / sd(d) with its noncentral-t 95 % CI; participants a "
              "two-tailed paired t-test at alpha = .05 needs for 80 % power"),
    )
    model_rows, carry_rows, sentences = _model_rows(measures.items, methods, periods)
    if model_rows:
        doc.add(Table(MODEL_COLUMNS, tuple(model_rows),
                      f"Linear mixed model value ~ method × period + (1 | participant), REML "
                      f"(statsmodels MixedLM); method effect = {methods[0]} − {methods[1]} "
                      "averaged over periods, period effect = period 2 − period 1 averaged over "
                      "methods; t tests, p and 95 % CIs on Satterthwaite degrees of freedom (as "
                      "lmerTest)"))
    if carry_rows:
        if explain:
            doc.add(Paragraph(CARRYOVER_TEXT))
        doc.add(Table(
            CARRY_COLUMNS, tuple(carry_rows),
            f"Carry-over check and first-period sensitivity analysis (difference = {methods[0]} "
            f"− {methods[1]}); first period: Welch two-sample t-test of the period-1 values "
            "(R's t.test(x, y)), n = participants who started with each method"))
        doc.add(*[Paragraph(text) for text in sentences])
    panels = _figure_panels(measures.items, adjusted)
    doc.add(Figure(name, paired_figure(panels, name), f"{figure_caption}; {STARS}."))


def _count_model(doc: Document, dvs: ParticipantDVs, methods: list[str]) -> None:
    """Attempts as capped counts and success as binary outcomes, per target (sensitivity models)."""
    if len(methods) != 2 or dvs.targets.empty:
        return
    t = dvs.targets.rename(columns={"session_id": "participant"})
    limits = sorted({int(x) for x in pd.to_numeric(t["attempt_limit"], errors="coerce").dropna()})
    cap = (f"at most {', '.join(map(str, limits))} real attempts per target" if limits
           else "no attempt limit")
    first, second = methods
    r = attempts_gee(t, first, second, cap)
    dispersion = poisson_dispersion(t, first, second)
    doc.add(Heading(4, "Attempts and success as counts and proportions"))
    doc.add(Paragraph(
        f"Sensitivity analyses on the per-target rows (the primary analysis of every measure is "
        f"its declared paired test above). {cap.capitalize()}; {r.at_cap} of {r.n_targets} "
        "targets ended at the cap without success: their attempt counts are right-censored. The "
        "Poisson GEE (log link, exchangeable correlation within participant, robust SE) enters "
        "them as observed, so its rate ratio is conservative toward 1 when one method hits the "
        "cap more often; the discrete-time survival model treats them as censored. "
        + _dispersion_text(dispersion)
        + " Success (a target reached or not) is modelled as binary, not as a per-participant "
        "proportion in a t-test or linear model."))
    if not r.ok:
        doc.add(Notice(f"Attempts count model {_why(r.message)}"))
    ratio = f"{first} / {second}"
    rows = []
    if r.ok:
        rows += [
            ("Poisson GEE", f"method ({ratio})", *_effect_text(r.method, ratio=True), "rate ratio"),
            ("Poisson GEE", "period (2 / 1)", *_effect_text(r.period, ratio=True), "rate ratio"),
        ]
    for model, label, unit in (
        (attempts_negbin(t, first, second), "Negative binomial GLM, participant-clustered SE",
         "rate ratio"),
        (attempts_survival(t, first, second), "Discrete-time survival (logit hazard of success "
         "at attempt k, ~ log k; censored at the cap; independence GEE)",
         "odds ratio of success per attempt (> 1: fewer attempts)"),
        (success_gee(t, first, second), "Binomial GEE of success (exchangeable)",
         "odds ratio of success"),
    ):
        if not model.ok:
            rows.append((label, DASH, _why(model.message), DASH, ""))
            continue
        if model.note:
            label = (f"{label.split(' (')[0]}: Firth's bias-reduced logistic regression instead "
                     f"({model.note}; targets treated as independent, Wald CI)")
        extra = f"; θ = {num(model.extra)}" if model.model == "negative binomial" else (
            f"; {int(model.extra)} successes in {model.n_rows} attempts"
            if model.model == "discrete-time survival" else "")
        rows += [
            (label, f"method ({ratio})", *_effect_text(model.method, ratio=True), unit + extra),
            (label, "period (2 / 1)", *_effect_text(model.period, ratio=True), unit),
        ]
    worst = censored_worst_rank(t, first, second)
    w = worst.test
    rows.append((
        "Paired Wilcoxon, a target at the cap scored limit + 1 (worst rank: attempts with the "
        "cap as censoring)", f"{first} − {second}",
        f"V = {num(w.statistic, 1)}" if worst.ok else _why(worst.message),
        pval(w.p) if worst.ok else DASH,
        f"per-participant mean score; {worst.n_censored} censored target(s)",
    ))
    caps = t.groupby("method")["at_cap"].agg(lambda v: int(v.fillna(False).astype(bool).sum()))
    n_t = t.groupby("method").size()
    doc.add(Table(
        ("Model", "Effect", "Ratio [95 % CI] or statistic", "p", "Scale"), tuple(rows),
        "Per-target models of attempts and success (Wald 95 % CIs on the log scale, "
        "exponentiated); targets at the cap per method: "
        + ", ".join(f"{m} {int(caps.get(m, 0))} of {int(n_t.get(m, 0))}" for m in methods),
    ))


def _dispersion_text(dispersion: float) -> str:
    if not math.isfinite(dispersion):
        return "The Poisson dispersion could not be computed."
    verdict = ("overdispersed: the GEE's robust SE and the negative binomial model allow for it"
               if dispersion > 1.5 else "no marked overdispersion" if dispersion >= 0.67 else
               "underdispersed (the cap and the floor of 1 bound the counts)")
    return (f"Overdispersion check: Pearson χ² / df of the Poisson GLM = {num(dispersion)} "
            f"({verdict}).")


def _preference_part(doc: Document, tables: dict, sessions: list[int], methods: list[str],
                     instrument: Instrument) -> None:
    qid = instrument.final_question.id
    prefs = preference_counts(tables["open_answers"], qid, sessions, methods)
    doc.add(Heading(3, "Stated preference"))
    total = int(prefs["count"].sum())
    if total == 0:
        doc.add(Notice(f"No answers to the final question '{qid}' among the included sessions."))
    else:
        rows = tuple((r.choice, str(r.count)) for r in prefs.itertuples())
        doc.add(Table(("Preferred", "Participants"), rows,
                      f"Answers to '{qid}' ({total} of {len(sessions)} included participants)"))
    comments = comment_counts(tables["open_answers"], sessions, exclude=qid)
    if not comments.empty:
        listed = ", ".join(f"{r.method}: {r.comments}" for r in comments.itertuples())
        doc.add(Paragraph(f"Free-text answers (read them in the CSV export): {listed}."))


def _periods(tables: dict, sessions: list[int]) -> pd.DataFrame:
    blocks = tables["blocks"]
    blocks = blocks[(blocks["kind"] == "test") & blocks["session_id"].isin(sessions)]
    out = blocks[["session_id", "method", "position"]].drop_duplicates(["session_id", "method"])
    out = out.assign(period=pd.to_numeric(out["position"], errors="coerce").astype(float) + 1)
    return out[["session_id", "method", "period"]]


def study_section(doc: Document, study: pd.Series, sessions: pd.DataFrame, tables: dict,
                  instrument: Instrument, domain: Optional[StudyDomainLike] = None,
                  counts: Optional[pd.Series] = None) -> None:
    """Append the section of one study (`study`: a row of the studies table, conditions a list);
    `domain` names the style dimensions and their units (labels without units if None);
    `counts`: the study's row of `Selection.counts` (exclusions, for the plan's deviations).
    A study with a registered analysis plan opens with its confirmatory analysis
    (`analysis.plan_section`); everything after it is marked exploratory."""
    study_id = str(study["id"])
    methods = [str(m) for m in study["conditions"]]
    ids = [int(s) for s in sessions["session_id"]]
    doc.add(Heading(2, f"Study {study_id}: {study['title']}"),
            Paragraph(f"Methods (conditions): {', '.join(methods) or DASH}. "
                      f"Included participants: {len(ids)}."))
    n_sim = int(sessions["simulated"].sum())
    if n_sim:
        doc.add(Notice(f"{n_sim} of the {len(ids)} included sessions are SIMULATED participants, "
                       "not human data."))
    plan = study_plan(tables, study_id)
    if not ids:
        if plan is not None:
            plan_part(doc, plan, {}, tables, study_id, counts)
        doc.add(Notice("No included sessions: nothing to analyse for this study."))
        return
    periods = _periods(tables, ids)
    dvs = participant_dvs(tables, ids)
    primary = declared_primary_tests()
    perf = None if dvs.values.empty else _dv_measures(domain, dvs, methods, primary)
    scale_doc = Document("")
    scales = _scale_measures(scale_doc, study_id, tables, ids, methods, instrument, primary)
    parts = [p for p in (perf, scales) if p is not None]
    # The per-dimension style errors restate the combined one: they are Holm-corrected as a
    # family of their own, never beside the measure they are the components of.
    family = [c for p in parts for m in p.items if not m.dv.startswith(COMPONENT_PREFIX) for c in m.comps]
    components = [c for p in parts for m in p.items if m.dv.startswith(COMPONENT_PREFIX) for c in m.comps]
    adjusted = {id(c): a for fam in (family, components) for c, a in zip(fam, adjust_family(fam))}
    n_family = sum(1 for c in family if math.isfinite(adjusted[id(c)].p_holm))
    if plan is not None:
        by_dv = {m.dv: m.comps[0] for p in parts for m in p.items if m.comps}
        plan_part(doc, plan, by_dv, tables, study_id, counts)
    doc.add(Paragraph(
        f"Tests: {TEST_RULE} Family for Holm's correction: all {len(family)} paired comparisons "
        f"of this study's task measures and questionnaire scales ({n_family} computable)"
        + (f"; the {len(components)} per-dimension style errors, components of the combined one, "
           "are corrected as a family of their own." if components else ".")
    ))
    doc.add(Heading(3, "Task performance"))
    if dvs.open_targets:
        doc.add(Notice(f"{dvs.open_targets} target(s) still open in completed sessions were left out."))
    if perf is None:
        doc.add(Notice("No finished test targets: no task-performance statistics."))
    else:
        _emit(doc, perf, adjusted, "Measure", (), "Per-participant means over targets, then "
              "mean (SE) across participants", f"{study_id}_performance",
              f"{study_id}: task performance per method: each line one participant, points and "
              "bars the mean and its 95 % CI", periods)
        _count_model(doc, dvs, methods)
    doc.add(Heading(3, "Questionnaire scales"))
    doc.add(*scale_doc.blocks)
    if scales is not None:
        _emit(doc, scales, adjusted, "Scale",
              ("items", *[f"Cronbach's alpha {m} [95 % CI]" for m in methods]),
              "Scale score = mean of its items on 1-7 (negative items as 8 − x); Cronbach's alpha "
              "per method (one questionnaire per participant), Feldt 95 % CI",
              f"{study_id}_scales", f"{study_id}: questionnaire scales per method (1-7): each "
              "line one participant, points and bars the mean and its 95 % CI", periods,
              explain=perf is None)
    _preference_part(doc, tables, ids, methods, instrument)
