"""The report section of one user study: DVs, survey scales, preferences, with figures."""

from __future__ import annotations

from dataclasses import dataclass, field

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
STARS = "* p < .05, ** p < .01, *** p < .001 (two-tailed paired t-test)"
COMPARISON_COLUMNS = (
    "Measure", "Difference", "n pairs", "Mean diff [95 % CI]", "t(df)", "p", "d_z",
    "n for 80 % power", "Note",
)


def _comparison_row(label: str, c: Comparison) -> tuple[str, ...]:
    t = c.test
    head = (label, f"{c.method_a} − {c.method_b}", str(c.n_pairs))
    if not t.ok:
        return (*head, DASH, DASH, DASH, DASH, DASH, f"not computed: {t.message}")
    notes = [] if c.power.ok else [f"power: {c.power.message}"]
    if c.n_unpaired:
        notes.append(f"{c.n_unpaired} participant(s) without both methods left out")
    return (
        *head,
        f"{num(t.mean_diff)} [{num(t.ci_low)}, {num(t.ci_high)}]",
        f"t({t.dof}) = {num(t.t)}",
        pval(t.p),
        num(t.cohen_dz),
        str(c.power.n_required) if c.power.ok else DASH,
        "; ".join(notes),
    )


@dataclass
class _Measures:
    """Rows of the descriptive and comparison tables and the figure panels of a set of measures."""

    methods: list[str]
    rows: list[tuple[str, ...]] = field(default_factory=list)
    comparisons: list[tuple[str, ...]] = field(default_factory=list)
    panels: list[Panel] = field(default_factory=list)

    def add(self, label: str, long: pd.DataFrame, extra: tuple[str, ...] = ()) -> None:
        """Describe and compare one measure (`long`: session_id, method, value)."""
        desc, comps = compare_methods(long, self.methods)
        by = {d.method: d for d in desc}
        cells = [mean_se(by[m].mean, by[m].se) if m in by else DASH for m in self.methods]
        counts = ", ".join(str(by[m].n) if m in by else "0" for m in self.methods)
        self.rows.append((label, *cells, counts, *extra))
        self.comparisons += [_comparison_row(label, c) for c in comps]
        self.panels.append(_panel(label, desc, comps))

    def emit(self, doc: Document, first: str, extra_columns: tuple[str, ...], caption: str,
             name: str, figure_caption: str) -> None:
        """Append the two tables and the figure."""
        columns = (first, *[f"{m} M (SE)" for m in self.methods], "n per method", *extra_columns)
        doc.add(
            Table(columns, tuple(self.rows), caption),
            Table(COMPARISON_COLUMNS, tuple(self.comparisons),
                  "Two-tailed paired t-tests (difference = first − second)"),
            Figure(name, bar_figure(self.panels, name), f"{figure_caption}; {STARS}."),
        )


def _panel(title: str, desc: list[Descriptive], comps: list[Comparison]) -> Panel:
    index = {d.method: k for k, d in enumerate(desc)}
    pairs = [(index[c.method_a], index[c.method_b], c.test.p)
             for c in comps if c.test.ok and c.test.p < 0.05]
    means, ses = [d.mean for d in desc], [d.se for d in desc]
    return Panel(title, [d.method for d in desc], means, ses, pairs)


def _dv_part(doc: Document, study_id: str, tables: dict, sessions: list[int],
             methods: list[str]) -> None:
    dvs = participant_dvs(tables, sessions)
    doc.add(Heading(3, "Task performance"))
    if dvs.open_targets:
        doc.add(Notice(f"{dvs.open_targets} target(s) still open in completed sessions were left out."))
    if dvs.values.empty:
        doc.add(Notice("No finished test targets: no task-performance statistics."))
        return
    measures = _Measures(methods)
    units = {"style_error": STYLE_UNITS, "task_error": TASK_UNITS}
    for column, label in DVS:
        values = dvs.values[["session_id", "method", column]].rename(columns={column: "value"})
        if values["value"].notna().sum() == 0:
            continue  # not measured in this study (e.g. task error in driving)
        if column == "sim_attempts" and not dvs.any_previews:
            continue
        unit = units.get(column, {}).get(study_id)
        measures.add(f"{label} ({unit})" if unit else label, values)
    measures.emit(doc, "Measure", (), "Per-participant means over targets, then mean (SE) "
                  "across participants", f"{study_id}_performance",
                  f"{study_id}: task performance per method, mean ± SE")


def _survey_part(doc: Document, study_id: str, tables: dict, sessions: list[int],
                 methods: list[str], instrument: Instrument) -> None:
    doc.add(Heading(3, "Questionnaire scales"))
    data = scale_data(tables["questionnaire_answers"], instrument, study_id, sessions)
    doc.add(*[Notice(note) for note in data.notes])
    if data.scores.empty:
        doc.add(Notice("No complete questionnaire scales among the included sessions."))
        return
    measures = _Measures(methods)
    for scale in data.scales:
        scores = data.scores[data.scores["scale"] == scale.id]
        if scores.empty:
            continue
        a = cronbach_alpha(data.items[scale.id])
        alpha = (f"{num(a.alpha)} [{num(a.ci_low)}, {num(a.ci_high)}] (n = {a.n})" if a.ok
                 else f"not computed: {a.message}")
        measures.add(scale.label, scores, (str(len(scale.items)), alpha))
    measures.emit(
        doc, "Scale", ("items", "Cronbach's alpha [95 % CI]"),
        "Scale score = mean of its items on 1-7 (negative items as 8 − x); alpha over all "
        "questionnaires of the study (participant × method), Feldt CI",
        f"{study_id}_scales", f"{study_id}: questionnaire scales per method (1-7), mean ± SE",
    )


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


def study_section(doc: Document, study: pd.Series, sessions: pd.DataFrame, tables: dict,
                  instrument: Instrument) -> None:
    """Append the section of one study (`study`: a row of the studies table, conditions a list)."""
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
    if not ids:
        doc.add(Notice("No included sessions: nothing to analyse for this study."))
        return
    _dv_part(doc, study_id, tables, ids, methods)
    _survey_part(doc, study_id, tables, ids, methods, instrument)
    _preference_part(doc, tables, ids, methods, instrument)
