"""The report section of one user study: DVs, survey scales, preferences, with figures."""

from __future__ import annotations

import pandas as pd

from analysis.document import Document, Figure, Heading, Notice, Paragraph, Table
from analysis.dvs import DVS, participant_dvs
from analysis.figures import Panel, bar_figure
from analysis.formatting import DASH, mean_se, num, pval
from analysis.paired import Comparison, Descriptive, compare_methods
from analysis.questionnaire import comment_counts, preference_counts, scale_data
from analysis.stats import cronbach_alpha
from surveys import Instrument

STYLE_UNITS = {"robot": "cm", "driving": "km/h & ft, Euclidean", "followup": "km/h & ft, Euclidean"}
TASK_UNITS = {"robot": "cm"}


def _comparison_row(label: str, c: Comparison) -> tuple[str, ...]:
    t = c.test
    name = f"{c.method_a} − {c.method_b}"
    if not t.ok:
        return (label, name, str(c.n_pairs), DASH, DASH, DASH, DASH, DASH, f"not computed: {t.message}")
    power = str(c.power.n_required) if c.power.ok else DASH
    note = "" if c.power.ok else f"power: {c.power.message}"
    if c.n_unpaired:
        note = (note + "; " if note else "") + f"{c.n_unpaired} participant(s) without both methods left out"
    return (
        label,
        name,
        str(c.n_pairs),
        f"{num(t.mean_diff)} [{num(t.ci_low)}, {num(t.ci_high)}]",
        f"t({t.dof}) = {num(t.t)}",
        pval(t.p),
        num(t.cohen_dz),
        power,
        note,
    )


COMPARISON_COLUMNS = (
    "Measure", "Difference", "n pairs", "Mean diff [95 % CI]", "t(df)", "p", "d_z",
    "n for 80 % power", "Note",
)


def _panel(title: str, desc: list[Descriptive], comps: list[Comparison]) -> Panel:
    index = {d.method: k for k, d in enumerate(desc)}
    pairs = [
        (index[c.method_a], index[c.method_b], c.test.p)
        for c in comps
        if c.test.ok and c.test.p < 0.05
    ]
    return Panel(title, [d.method for d in desc], [d.mean for d in desc], [d.se for d in desc], pairs)


def _descriptive_row(label: str, desc: list[Descriptive], methods: list[str]) -> tuple[str, ...]:
    by = {d.method: d for d in desc}
    cells = [mean_se(by[m].mean, by[m].se) if m in by else DASH for m in methods]
    return (label, *cells, ", ".join(str(by[m].n) if m in by else "0" for m in methods))


def _dv_part(doc: Document, study_id: str, tables: dict, sessions: list[int], methods: list[str]) -> None:
    dvs = participant_dvs(tables, sessions)
    doc.add(Heading(3, "Task performance"))
    if dvs.open_targets:
        doc.add(Notice(f"{dvs.open_targets} target(s) still open in completed sessions were left out."))
    if dvs.values.empty:
        doc.add(Notice("No finished test targets: no task-performance statistics."))
        return
    rows, comp_rows, panels = [], [], []
    for column, label in DVS:
        values = dvs.values[["session_id", "method", column]].rename(columns={column: "value"})
        if values["value"].notna().sum() == 0:
            continue  # not measured in this study (e.g. task error in driving)
        if column == "sim_attempts" and not dvs.any_previews:
            continue
        unit = {"style_error": STYLE_UNITS, "task_error": TASK_UNITS}.get(column, {}).get(study_id)
        label = f"{label} ({unit})" if unit else label
        desc, comps = compare_methods(values, methods)
        rows.append(_descriptive_row(label, desc, methods))
        comp_rows += [_comparison_row(label, c) for c in comps]
        panels.append(_panel(label, desc, comps))
    caption = "Per-participant means over targets, then mean (SE) across participants"
    doc.add(
        Table(("Measure", *[f"{m} M (SE)" for m in methods], "n per method"), tuple(rows), caption),
        Table(COMPARISON_COLUMNS, tuple(comp_rows), "Two-tailed paired t-tests (difference = first − second)"),
        Figure(f"{study_id}_performance", bar_figure(panels, f"{study_id}_performance"),
               f"{study_id}: task performance per method, mean ± SE; * p < .05, ** p < .01, *** p < .001 (paired t-test)."),
    )


def _survey_part(
    doc: Document, study_id: str, tables: dict, sessions: list[int], methods: list[str], instrument: Instrument
) -> None:
    doc.add(Heading(3, "Questionnaire scales"))
    data = scale_data(tables["questionnaire_answers"], instrument, study_id, sessions)
    for note in data.notes:
        doc.add(Notice(note))
    if data.scores.empty:
        doc.add(Notice("No complete questionnaire scales among the included sessions."))
        return
    rows, comp_rows, panels = [], [], []
    for scale in data.scales:
        scores = data.scores[data.scores["scale"] == scale.id]
        if scores.empty:
            continue
        alpha = cronbach_alpha(data.items[scale.id])
        alpha_text = (
            f"{num(alpha.alpha)} [{num(alpha.ci_low)}, {num(alpha.ci_high)}] (n = {alpha.n})"
            if alpha.ok
            else f"not computed: {alpha.message}"
        )
        desc, comps = compare_methods(scores, methods)
        rows.append((*_descriptive_row(scale.label, desc, methods), str(len(scale.items)), alpha_text))
        comp_rows += [_comparison_row(scale.label, c) for c in comps]
        panels.append(_panel(scale.label, desc, comps))
    doc.add(
        Table(
            ("Scale", *[f"{m} M (SE)" for m in methods], "n per method", "items", "Cronbach's alpha [95 % CI]"),
            tuple(rows),
            "Scale score = mean of its items on 1-7 (negative items as 8 − x); alpha over all "
            "questionnaires of the study (participant × method), Feldt CI",
        ),
        Table(COMPARISON_COLUMNS, tuple(comp_rows), "Two-tailed paired t-tests (difference = first − second)"),
        Figure(f"{study_id}_scales", bar_figure(panels, f"{study_id}_scales"),
               f"{study_id}: questionnaire scales per method (1-7), mean ± SE; * p < .05, ** p < .01, *** p < .001."),
    )


def _preference_part(
    doc: Document, tables: dict, sessions: list[int], methods: list[str], instrument: Instrument
) -> None:
    qid = instrument.final_question.id
    prefs = preference_counts(tables["open_answers"], qid, sessions, methods)
    doc.add(Heading(3, "Stated preference"))
    total = int(prefs["count"].sum())
    if total == 0:
        doc.add(Notice(f"No answers to the final question '{qid}' among the included sessions."))
    else:
        doc.add(Table(("Preferred", "Participants"),
                      tuple((r.choice, str(r.count)) for r in prefs.itertuples()),
                      f"Answers to '{qid}' ({total} of {len(sessions)} included participants)"))
    comments = comment_counts(tables["open_answers"], sessions, exclude=qid)
    if not comments.empty:
        doc.add(Paragraph("Free-text answers (read them in the CSV export): "
                          + ", ".join(f"{r.method}: {r.comments}" for r in comments.itertuples()) + "."))


def study_section(
    doc: Document, study: pd.Series, sessions: pd.DataFrame, tables: dict, instrument: Instrument
) -> None:
    """Append the section of one study (`study`: a row of the studies table)."""
    study_id = str(study["id"])
    doc.add(Heading(2, f"Study {study_id}: {study['title']}"))
    ids = [int(s) for s in sessions["session_id"]]
    conditions = study["conditions"] if isinstance(study["conditions"], list) else []
    methods = [str(m) for m in conditions]
    doc.add(Paragraph(f"Methods (conditions): {', '.join(methods) or DASH}. "
                      f"Included participants: {len(ids)}."))
    n_sim = int(sessions["simulated"].sum())
    if n_sim:
        doc.add(Notice(f"{n_sim} of the {len(ids)} included sessions are SIMULATED participants, "
                       "not human data."))
    if len(ids) == 0:
        doc.add(Notice("No included sessions: nothing to analyse for this study."))
        return
    _dv_part(doc, study_id, tables, ids, methods)
    _survey_part(doc, study_id, tables, ids, methods, instrument)
    _preference_part(doc, tables, ids, methods, instrument)
