"""The registered analysis plan (issue 34 item 5): protocol schema, `pecan-study plan`, the freeze
at the first enrollment, refusal of a later change, dated amendments, and the report's
confirmatory section and deviations.

Power references (R 4.2.2, pwr 1.3-0):
    pwr.t.test(d = .43, sig.level = .05 / 3, power = .8, type = "paired")$n   59.5155072402
    pwr.t.test(d = .43, n = 64, sig.level = .05 / 3, type = "paired")$power   0.833304866114
    pwr.t.test(d = 1.0, sig.level = .05 / 2, power = .9, type = "paired")$n   15.0632348839
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from study.cli import participants_cmd, plan_cmd, report_cmd
from study.protocols import PROTOCOL_DIR, PROTOCOLS_ENV

PLAN = """
plan:
  hypotheses:
    - {id: H1, statement: "PECAN needs fewer real attempts per target.", dv: attempts,
       direction: "pecan < aprel", test: wilcoxon}
    - {id: H2, statement: "PECAN's last attempts are closer to the target.", dv: style_error,
       direction: "pecan < aprel", test: t}
    - {id: H3, statement: "PECAN is rated more intuitive.", dv: "scale:intuitive",
       direction: "aprel < pecan", test: t}
  alpha: 0.05
  correction: holm
  sample_size:
    planned: 64
    power: 0.8
    basis: estimate
    pilot: {source: "follow-up pilot, 10 simulated participants", hypothesis: H3, dz: 0.43,
            ci: [-0.23, 1.07]}
  stopping_rule: "Enroll until 64 participants completed both methods; no interim analysis."
"""


@pytest.fixture
def protocols(tmp_path, monkeypatch) -> Path:
    """A protocols folder whose followup.yaml declares PLAN."""
    folder = tmp_path / "protocols"
    folder.mkdir()
    for name in ("followup", "driving"):
        shutil.copy(PROTOCOL_DIR / f"{name}.yaml", folder / f"{name}.yaml")
    with open(folder / "followup.yaml", "a", encoding="utf-8") as f:
        f.write(PLAN)
    monkeypatch.setenv(PROTOCOLS_ENV, str(folder))
    return folder


@pytest.fixture(scope="module")
def cli() -> typer.Typer:
    app = typer.Typer()
    for module in (plan_cmd, participants_cmd, report_cmd):
        module.register(app)
    return app


def run(cli: typer.Typer, *args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


def _edit(protocols: Path, old: str, new: str) -> None:
    path = protocols / "followup.yaml"
    text = path.read_text(encoding="utf-8")
    assert old in text
    path.write_text(text.replace(old, new), encoding="utf-8")


def _load(protocols: Path):  # noqa: ANN202
    from study.protocols.schema import parse_protocol
    from study.protocols import read_protocol_file

    path = protocols / "followup.yaml"
    return parse_protocol(path, read_protocol_file(path))


def test_plan_section_parses_into_typed_fields(protocols) -> None:
    plan = _load(protocols).plan
    assert [h.id for h in plan.hypotheses] == ["H1", "H2", "H3"]
    h3 = plan.hypotheses[2]
    assert (h3.dv, h3.lower, h3.higher, h3.test) == ("scale:intuitive", "aprel", "pecan", "t")
    assert plan.sample_size.pilot.ci == (-0.23, 1.07) and plan.correction == "holm"


@pytest.mark.parametrize("old, new, needle", [
    ("correction: holm", "corection: holm", "did you mean 'correction'?"),
    ("direction: \"pecan < aprel\", test: t}", "direction: \"pecan < segma\", test: t}",
     "plan.hypotheses[1].direction"),
    ("dv: style_error,", "dv: style_eror,", "did you mean 'style_error'?"),
    ("dv: \"scale:intuitive\"", "dv: \"scale:fun\"", "plan.hypotheses[2].dv"),
    ("ci: [-0.23, 1.07]", "ci: [0.5, 1.07]", "must be [low, high] around dz = 0.43"),
    ("basis: estimate", "basis: ci_bound", "includes 0: no bound gives a sample size"),
    ("test: wilcoxon}", "test: sign}", "must be one of ['t', 'wilcoxon']"),
    ("hypothesis: H3", "hypothesis: H4", "plan.sample_size.pilot.hypothesis"),
    ("alpha: 0.05", "alpha: 5", "plan.alpha"),
])
def test_bad_plan_fields_are_refused_by_name(protocols, old, new, needle) -> None:
    _edit(protocols, old, new)
    with pytest.raises(ValueError, match="followup.yaml: field") as err:
        _load(protocols)
    assert needle in str(err.value)


def test_power_analysis_gives_the_sample_size_as_r(protocols) -> None:
    from study.plan import plan_power

    p = plan_power(_load(protocols).plan)
    # alpha / 3 under Holm, paired t at |d_z| = 0.43: R's n = 59.52 -> 60; power at 64: 0.8333
    assert (p.n_t, p.n_required) == (60, 60) and p.alpha == pytest.approx(0.05 / 3)
    assert p.achieved == pytest.approx(0.833304866114, abs=1e-6)
    # powered by the Wilcoxon hypothesis at the CI bound: d = 1.0, alpha / 2 (one hypothesis
    # dropped), power .9: R's n = 15.06 -> 16 for t, / 0.864 -> 19 for the signed-rank test
    _edit(protocols, "    - {id: H3, statement: \"PECAN is rated more intuitive.\", dv: \"scale:intuitive\",\n"
          "       direction: \"aprel < pecan\", test: t}\n", "")
    _edit(protocols, "power: 0.8", "power: 0.9")
    _edit(protocols, "basis: estimate", "basis: ci_bound")
    _edit(protocols, "hypothesis: H3, dz: 0.43,\n            ci: [-0.23, 1.07]",
          "hypothesis: H1, dz: -1.5,\n            ci: [-2.5, -1.0]")
    p = plan_power(_load(protocols).plan)
    assert (p.effect, p.n_t, p.n_required) == (1.0, 16, 19)


def test_plan_markdown_is_deterministic_and_ends_in_its_hash(protocols) -> None:
    from study.plan import HASH_LINE, markdown_hash, plan_markdown
    from study.protocols import read_protocol_file

    protocol, data = _load(protocols), read_protocol_file(protocols / "followup.yaml")
    md = plan_markdown(protocol, data)
    assert md == plan_markdown(protocol, data)
    above, line = md.rsplit(HASH_LINE, 1)
    assert line == markdown_hash(md) + "\n" and md.endswith("\n")
    assert markdown_hash(md) == hashlib.sha256(above.encode("utf-8")).hexdigest()
    for text in ("| H3 | PECAN is rated more intuitive. | scale:intuitive | aprel < pecan | paired t",
                 "Holm's correction over the 3 hypotheses", "**64 participants**",
                 "α / 3 = 0.01667", "n = 60.", "Power at the planned n: 0.833.",
                 "Enroll until 64 participants", "## Exclusions"):
        assert text in md, text
    _edit(protocols, "planned: 64", "planned: 40")
    with pytest.raises(ValueError, match="'plan.sample_size.planned' is 40, below the 60"):
        plan_markdown(_load(protocols), read_protocol_file(protocols / "followup.yaml"))


def test_plan_frozen_at_first_enrollment_then_refused_or_amended(protocols, cli, tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    out_md = tmp_path / "plan.md"
    code, out, err = run(cli, "plan", "--study", "followup", "--url", url, "--out", str(out_md))
    assert code == 0, err
    assert "plan registered in the database; not frozen yet" in out and out_md.is_file()
    # before enrollment the plan may still change: it is replaced, not amended
    _edit(protocols, "planned: 64", "planned: 66")
    code, out, err = run(cli, "plan", "--study", "followup", "--url", url, "--out", str(out_md))
    assert code == 0 and "plan replaced (plan.sample_size.planned) in the database" in out, err
    code, out, err = run(cli, "participants", "add", "P01", "--study", "followup", "--url", url)
    assert code == 0 and "registered P01 in followup" in out, err

    from db.plans import stored_plan
    from db.session import open_existing

    engine = open_existing(url)
    try:
        frozen = stored_plan(engine, "followup")
    finally:
        engine.dispose()
    assert frozen.frozen_at is not None and frozen.plan["sample_size"]["planned"] == 66
    # a change after the freeze: refused by `plan` and by every enrollment
    _edit(protocols, "alpha: 0.05", "alpha: 0.1")
    code, out, err = run(cli, "plan", "--study", "followup", "--url", url, "--out", str(out_md))
    assert code == 1 and "frozen at" in err and "(plan.alpha)" in err and "--amend" in err
    code, out, err = run(cli, "participants", "add", "P02", "--study", "followup", "--url", url)
    assert code == 1 and "frozen at" in err and "P02" not in out
    # recorded as a dated amendment: then enrollment goes on
    code, out, err = run(cli, "plan", "--study", "followup", "--url", url, "--out", str(out_md),
                         "--amend", "alpha raised after the ethics board's review")
    assert code == 0 and "plan amended (plan.alpha) in the database; frozen since" in out, err
    code, out, err = run(cli, "participants", "add", "P02", "--study", "followup", "--url", url)
    assert code == 0, err
    code, out, err = run(cli, "plan", "--study", "followup", "--url", url, "--out", str(out_md),
                         "--amend", "again")
    assert code == 1 and "nothing changed" in err
    # the report opens the study with the plan and lists the amendment among the deviations
    rep = tmp_path / "rep"
    code, out, err = run(cli, "report", "--url", url, "--out", str(rep))
    assert code == 0, err
    md = (rep / "report.md").read_text(encoding="utf-8")
    assert "### Confirmatory analysis (as registered)" in md
    assert "frozen at the first enrollment" in md and "α = 0.10" in md
    assert "Amendment of " in md and "alpha raised after the ethics board's review (changed: plan.alpha" in md
    assert "Sample size: 0 participant(s) analysed with both methods, fewer than the 66 planned" in md
    assert "not testable: no data for this dependent variable" in md


def test_amend_before_the_freeze_is_refused(protocols, cli, tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    code, out, err = run(cli, "plan", "--study", "followup", "--url", url, "--out",
                         str(tmp_path / "p.md"), "--amend", "why")
    assert code == 1 and "not frozen" in err


def test_protocol_without_plan_enrolls_as_before(protocols, cli, tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    code, out, err = run(cli, "plan", "--study", "driving", "--url", url, "--no-register",
                         "--out", str(tmp_path / "p.md"))
    assert code == 1 and "has no plan section" in err
    code, out, err = run(cli, "participants", "add", "P01", "--study", "driving", "--url", url)
    assert code == 0 and "analysis plan" not in out, err


def test_pilot_registers_and_freezes_the_plan(protocols, tmp_path) -> None:
    from db.plans import stored_plan
    from db.session import open_existing
    from study.cli import pilot_cmd

    app = typer.Typer()
    pilot_cmd.register(app)
    plan_cmd.register(app)
    url = f"sqlite:///{tmp_path / 'pilot.sqlite'}"
    code, out, err = run(app, "pilot", "--protocol", "followup", "--participants", "2",
                         "--seed", "0", "--url", url, "--no-report")
    assert code == 0, err
    engine = open_existing(url)
    try:
        plan = stored_plan(engine, "followup")
    finally:
        engine.dispose()
    assert plan is not None and plan.frozen_at is not None and plan.amendments == 0
    code, out, err = run(app, "plan", "--study", "followup", "--url", url, "--out",
                         str(tmp_path / "p.md"))
    assert code == 0 and "plan unchanged in the database; frozen since" in out, err
    # --pilot: the declared d_z [CI] must be the pilot database's (as the report computes them)
    code, out, err = run(app, "plan", "--study", "followup", "--no-register", "--out",
                         str(tmp_path / "p.md"), "--pilot", url)
    assert code == 1 and "declares d_z = 0.43 [-0.23, 1.07] for scale:intuitive, but the pilot " \
        "database gives d_z = " in err and "(pecan − aprel, n = 2)" in err
    from analysis.plan_section import pilot_comparisons

    dz = pilot_comparisons(url, "followup", ["pecan", "aprel"])["scale:intuitive"].dz
    _edit(protocols, "dz: 0.43,\n            ci: [-0.23, 1.07]",
          f"dz: {dz.dz:.2f},\n            ci: [{dz.ci_low:.2f}, {dz.ci_high:.2f}]")
    _edit(protocols, "planned: 64", "planned: 4000")  # whatever n two pilot participants imply
    _edit(protocols, "Enroll until 64", "Enroll until 4000")
    code, out, err = run(app, "plan", "--study", "followup", "--no-register", "--out",
                         str(tmp_path / "p.md"), "--pilot", url)
    assert code == 0 and "pilot estimate of H3 (scale:intuitive) matches the pilot database" in out, err


def test_protocol_check_reports_an_underpowered_plan(protocols) -> None:
    from study.protocols.check import check_file

    assert check_file(protocols / "followup.yaml").errors == []
    _edit(protocols, "planned: 64", "planned: 30")
    errors = check_file(protocols / "followup.yaml").errors
    assert len(errors) == 1 and "'plan.sample_size.planned' is 30, below the 60" in errors[0]
