"""The registered analysis plan of a study (issue 34 item 5).

A protocol's `plan` section (`study.protocols.schema.AnalysisPlan`) declares the confirmatory
hypotheses (DV, direction, test), alpha, the correction over the hypotheses, the planned sample
size with the pilot estimate that powers it, and the stopping rule. `plan_markdown` writes it as
Markdown ending in its content hash (SHA-256 of the text above the hash line); `register_plan`
stores it in the database before enrollment (`pecan-study plan --study ID --url URL`). The first
enrollment freezes it (`db.enrollment.register_participant` sets `frozen_at`); afterwards a
changed protocol (plan or any other field, by the protocol content hash) is refused by
`ensure_plan` (every enrollment path calls it) and by `register_plan`, unless recorded as a
dated amendment with a reason (`--amend REASON`), which the report lists.

Power analysis: two-tailed paired t (statsmodels `TTestPower`, `analysis.power`) at the pilot's
|d_z| (`basis: estimate`) or at its 95 % CI bound nearer 0 (`ci_bound`), at alpha / k for k
hypotheses under Holm or Bonferroni (Holm's smallest threshold: the conservative choice); a
hypothesis tested by the Wilcoxon signed-rank test needs n_t / 0.864 (the signed-rank test's
minimum asymptotic relative efficiency to t, Hodges & Lehmann 1956), rounded up.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import json
import math
from dataclasses import dataclass
from typing import Any, Optional

from analysis.power import paired_sample_size
from analysis.selection import FILTER_RULES
from db.session import Engine
from study.protocols.schema import AnalysisPlan, Protocol

WILCOXON_ARE = 0.864  # minimum asymptotic relative efficiency of the signed-rank test to t
HASH_LINE = "Content hash (SHA-256 of the text above this line): "


def content_hash(data: Any) -> str:
    """SHA-256 (hex) of `data` as canonical JSON (sorted keys, no whitespace, UTF-8)."""
    text = json.dumps(data, sort_keys=True, ensure_ascii=False, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class PlanPower:
    """The sample size the plan's power analysis gives."""

    effect: float  # |d_z| the n is computed at
    alpha: float  # per-test alpha of the power analysis (alpha / k under a correction)
    n_t: int  # paired t
    n_required: int  # for the powering hypothesis's test (Wilcoxon: n_t / 0.864)
    achieved: float  # power of the paired t at the planned n (Wilcoxon: at 0.864 n)


def plan_power(plan: AnalysisPlan) -> PlanPower:
    """Sample size from the pilot effect (module doc); ValueError if it cannot be computed."""
    from statsmodels.stats.power import TTestPower

    ss, pilot = plan.sample_size, plan.sample_size.pilot
    low, high = pilot.ci
    effect = abs(pilot.dz) if ss.basis == "estimate" else min(abs(low), abs(high))
    k = len(plan.hypotheses)
    alpha = plan.alpha if plan.correction == "none" else plan.alpha / k
    r = paired_sample_size(effect, power=ss.power, alpha=alpha)
    if not r.ok or r.n_required is None:
        raise ValueError(f"the power analysis at d_z = {effect:g} failed: {r.message}")
    test = next(h.test for h in plan.hypotheses if h.id == pilot.hypothesis)
    n = r.n_required if test == "t" else math.ceil(r.n_required / WILCOXON_ARE)
    n_eff = ss.planned if test == "t" else ss.planned * WILCOXON_ARE
    achieved = float(TTestPower().power(effect_size=effect, nobs=n_eff, alpha=alpha,
                                        alternative="two-sided"))
    return PlanPower(effect, alpha, r.n_required, n, achieved)


def _describe_power(plan: AnalysisPlan, p: PlanPower) -> list[str]:
    ss, pilot = plan.sample_size, plan.sample_size.pilot
    basis = ("its point estimate" if ss.basis == "estimate" else
             "its 95 % CI bound nearer 0 (a conservative effect)")
    per_test = (f"α / {len(plan.hypotheses)} = {p.alpha:.4g} (the smallest {plan.correction.capitalize()} "
                "threshold)" if plan.correction != "none" else f"α = {p.alpha:g}")
    test = next(h.test for h in plan.hypotheses if h.id == pilot.hypothesis)
    lines = [
        f"Planned sample size: **{ss.planned} participants** completing both methods.",
        "",
        f"Power analysis: pilot estimate of {pilot.hypothesis} ({pilot.source}): d_z = "
        f"{pilot.dz:.2f}, 95 % CI [{pilot.ci[0]:.2f}, {pilot.ci[1]:.2f}]; computed at {basis}, "
        f"|d_z| = {p.effect:.2f}, two-tailed paired t at {per_test}, power {ss.power:g} "
        f"(statsmodels TTestPower): n = {p.n_t}.",
    ]
    if test == "wilcoxon":
        lines.append(f"{pilot.hypothesis} is tested by the Wilcoxon signed-rank test: n = "
                     f"{p.n_t} / {WILCOXON_ARE} (its minimum asymptotic relative efficiency to t) "
                     f"→ {p.n_required}.")
    lines.append(f"Power at the planned n: {p.achieved:.3f}.")
    return lines


def plan_markdown(protocol: Protocol, data: dict[str, Any]) -> str:
    """The plan of `protocol` (raw file content `data`) as Markdown ending in its hash line.

    ValueError if the protocol has no plan or the planned n is below the power analysis's."""
    plan = protocol.plan
    if plan is None:
        raise ValueError(f"protocol {protocol.id!r} has no plan section ({protocol.path})")
    power = plan_power(plan)
    if plan.sample_size.planned < power.n_required:
        raise ValueError(
            f"protocol {protocol.path}: field 'plan.sample_size.planned' is "
            f"{plan.sample_size.planned}, below the {power.n_required} participants its power "
            f"analysis requires (power {plan.sample_size.power:g} at |d_z| = {power.effect:.2f}, "
            f"per-test α {power.alpha:.4g})")
    conditions = " and ".join(protocol.conditions)
    limit = (f"at most {protocol.attempt_limit} real attempts per target" if protocol.attempt_limit
             else "no attempt limit")
    lines = [
        f"# Analysis plan: {protocol.id} ({protocol.title})",
        "",
        f"Protocol file `{protocol.path.name}`, content hash (SHA-256 of its canonical JSON) "
        f"`{content_hash(data)}`. Registered before the first participant; frozen when the first "
        "participant enrolls: a later change of the protocol is refused or recorded as a dated "
        "amendment that the report lists.",
        "",
        "## Design",
        "",
        f"Within subjects: every participant uses {conditions}, in counterbalanced order; "
        f"{protocol.n_targets} test target(s) per method in the tasks "
        f"{', '.join(protocol.tasks)}; {limit}.",
        "",
        "## Confirmatory hypotheses",
        "",
        "| Id | Hypothesis | Dependent variable | Direction | Test (two-tailed, paired) |",
        "| --- | --- | --- | --- | --- |",
    ]
    names = {"t": "paired t-test", "wilcoxon": "Wilcoxon signed-rank test"}
    for h in plan.hypotheses:
        lines.append(f"| {h.id} | {h.statement} | {h.dv} | {h.direction} | {names[h.test]} |")
    correction = {"holm": "Holm's correction", "bonferroni": "Bonferroni's correction",
                  "none": "no correction"}[plan.correction]
    lines += [
        "",
        "The dependent variables are those of the report (`db.dictionary.DV_DEFINITIONS`): per "
        "participant and method the mean over the test targets; `scale:<id>` a questionnaire "
        "scale's score.",
        "",
        "## Alpha and correction",
        "",
        f"α = {plan.alpha:g}, two-tailed; {correction} over the {len(plan.hypotheses)} "
        "hypotheses (the confirmatory family). A hypothesis is supported when its corrected p < α "
        "and the mean difference has the predicted sign. Every other analysis in the report is "
        "exploratory.",
        "",
        "## Sample size",
        "",
        *_describe_power(plan, power),
        "",
        "## Stopping rule",
        "",
        plan.stopping_rule,
        "",
        "## Exclusions",
        "",
        *[f"- {rule}" for rule in FILTER_RULES],
        "",
    ]
    above = "\n".join(lines) + "\n"  # every byte before the hash line
    return f"{above}{HASH_LINE}{hashlib.sha256(above.encode('utf-8')).hexdigest()}\n"


def markdown_hash(markdown: str) -> str:
    """The content hash a plan's Markdown ends with."""
    return markdown.rstrip("\n").rsplit(HASH_LINE, 1)[1]


def plan_record(plan: AnalysisPlan) -> dict[str, Any]:
    """The plan as JSON for the database (the report reads hypotheses, alpha, correction, n)."""
    record = dataclasses.asdict(plan)
    record["hypotheses"] = [dict(h, lower=x.lower, higher=x.higher)
                            for h, x in zip(record["hypotheses"], plan.hypotheses)]
    return record


def changed_fields(old: Any, new: Any, where: str = "") -> list[str]:
    """Dotted paths of the protocol fields that differ (top level and inside sections)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in sorted(set(old) | set(new), key=str):
            path = f"{where}.{key}" if where else str(key)
            if key not in old or key not in new:
                out.append(path)
            elif old[key] != new[key]:
                out.extend(changed_fields(old[key], new[key], path))
        return out
    return [] if old == new else [where or "(whole file)"]


@dataclass(frozen=True)
class Registration:
    """What `register_plan` did: registered, replaced (before enrollment), unchanged, amended."""

    status: str
    plan_hash: str
    changes: tuple[str, ...] = ()
    frozen_at: Optional[dt.datetime] = None


def register_plan(engine: Engine, protocol: Protocol, data: dict[str, Any], *, now: dt.datetime,
                  amend: Optional[str] = None) -> Registration:
    """Store the plan of `protocol` for its study (the study row is created if missing).

    Before the first enrollment the plan may be replaced; after it an unchanged protocol is a
    no-op, a changed one raises `db.plans.PlanFrozen` unless `amend` gives the reason, which
    records a dated amendment."""
    from db import plans
    from db.enrollment import ensure_study

    markdown = plan_markdown(protocol, data)
    digest, proto = markdown_hash(markdown), content_hash(data)
    record = plan_record(protocol.plan)  # type: ignore[arg-type]  # plan_markdown checked it
    stored = plans.stored_plan(engine, protocol.id)
    if stored is None:
        ensure_study(engine, protocol.id, protocol.title, list(protocol.conditions), now=now)
    changes = () if stored is None else tuple(changed_fields(stored.protocol, data))
    if stored is not None and stored.frozen_at is not None and changes:
        if amend is None:
            raise plans.PlanFrozen(_frozen_message(protocol, stored.frozen_at, changes))
        plans.amend_plan(engine, protocol.id, record, data, markdown, digest, proto, amend,
                         list(changes), now=now)
        return Registration("amended", digest, changes, stored.frozen_at)
    if stored is not None and stored.frozen_at is not None and amend is None:
        # same protocol: the frozen Markdown stands (even if this version would word it anew)
        return Registration("unchanged", stored.plan_hash, (), stored.frozen_at)
    if amend is not None:
        raise ValueError("--amend records a change of a frozen plan: "
                         + ("nothing changed" if stored is not None and stored.frozen_at
                            else "no participant has enrolled yet, so the plan is not frozen"))
    plans.save_plan(engine, protocol.id, record, data, markdown, digest, proto, now=now)
    status = ("registered" if stored is None else "unchanged" if not changes and
              stored.plan_hash == digest else "replaced")
    after = plans.stored_plan(engine, protocol.id)  # frozen at once if sessions already exist
    return Registration(status, digest, changes, None if after is None else after.frozen_at)


def _frozen_message(protocol: Protocol, frozen_at: dt.datetime, changes: tuple[str, ...]) -> str:
    return (f"the analysis plan of {protocol.id!r} was frozen at {frozen_at:%Y-%m-%d %H:%M} UTC "
            f"(first enrollment), but the protocol changed since ({', '.join(changes)}); undo the "
            f"change, or record it as an amendment: pecan-study plan --study {protocol.id} "
            "--url URL --amend \"REASON\"")


def ensure_plan(engine: Engine, protocol: Protocol, data: dict[str, Any], *,
                now: dt.datetime) -> Optional[Registration]:
    """Before an enrollment: register the protocol's plan if the study has none yet (so the
    enrollment freezes it), and refuse (`db.plans.PlanFrozen`) when the protocol changed after
    the freeze without an amendment. None when neither the protocol nor the database has a
    plan."""
    from db import plans

    stored = plans.stored_plan(engine, protocol.id)
    if protocol.plan is None and stored is None:
        return None
    if protocol.plan is None:
        raise plans.PlanFrozen(f"the study {protocol.id!r} has a registered analysis plan but its "
                               f"protocol {protocol.path} no longer declares one")
    if stored is not None and stored.frozen_at is not None:
        changes = tuple(changed_fields(stored.protocol, data))
        if changes:
            raise plans.PlanFrozen(_frozen_message(protocol, stored.frozen_at, changes))
        return Registration("unchanged", stored.plan_hash, (), stored.frozen_at)
    return register_plan(engine, protocol, data, now=now)


PILOT_TOLERANCE = 0.005  # the plan gives d_z and its CI to 2 decimals


def check_pilot(protocol: Protocol, db_url: str) -> str:
    """Check the plan's pilot d_z and 95 % CI against the pilot database they came from (the
    report's computation: first − second condition, noncentral-t CI); ValueError naming both
    when they differ by more than 0.005. Returns a one-line confirmation."""
    from analysis.plan_section import pilot_comparisons

    plan = protocol.plan
    if plan is None:
        raise ValueError(f"protocol {protocol.id!r} has no plan section ({protocol.path})")
    pilot = plan.sample_size.pilot
    h = next(x for x in plan.hypotheses if x.id == pilot.hypothesis)
    comparison = pilot_comparisons(db_url, protocol.id, protocol.conditions).get(h.dv)
    if comparison is None or comparison.dz is None or not comparison.dz.ok:
        why = "no data" if comparison is None or comparison.dz is None else comparison.dz.message
        raise ValueError(f"the pilot database gives no d_z for {h.dv} ({h.id}): {why}")
    dz = comparison.dz
    found = (dz.dz, dz.ci_low, dz.ci_high)
    declared = (pilot.dz, *pilot.ci)
    text = (f"d_z = {dz.dz:.2f} [{dz.ci_low:.2f}, {dz.ci_high:.2f}] "
            f"({protocol.conditions[0]} − {protocol.conditions[1]}, n = {comparison.n_pairs})")
    if any(abs(a - b) > PILOT_TOLERANCE for a, b in zip(found, declared)):
        raise ValueError(f"protocol {protocol.path}: field 'plan.sample_size.pilot' declares d_z = "
                         f"{pilot.dz:g} [{pilot.ci[0]:g}, {pilot.ci[1]:g}] for {h.dv}, but the "
                         f"pilot database gives {text}")
    return f"pilot estimate of {h.id} ({h.dv}) matches the pilot database: {text}"
