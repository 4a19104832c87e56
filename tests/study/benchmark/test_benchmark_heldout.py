"""`pecan-study benchmark --heldout` (study.benchmark.heldout): sets, methods, goal marks, and one
tiny run through the command (1-2 runs of 5 optimiser steps on reach-3, seconds)."""

from __future__ import annotations

import csv
import json
import math

import pytest
from typer.testing import CliRunner

from study.benchmark import heldout as ho
from study.cli import app


def test_every_env_has_a_held_out_set_and_bad_names_are_refused() -> None:
    from study.benchmark.envs import available_envs

    assert set(available_envs()) <= {s.env for s in ho.SETS.values()}
    assert {s.name for s in ho.SETS.values() if s.status == "held-out family"} == {"platforms", "reach-3", "reach-2"}
    assert ho.parse_sets("reach-3, reach-2") == ("reach-3", "reach-2")
    assert ho.parse_sets(None) == tuple(ho.SETS)
    with pytest.raises(ValueError, match="unknown held-out set.*mars; valid sets: driving, robot-arm"):
        ho.parse_sets("reach-3,mars")
    assert ho.split_methods(("pecan", "paper:pecan", "segma")) == {"ours": ("pecan", "segma"), "paper": ("pecan",)}
    with pytest.raises(ValueError, match="unknown method 'pecan-no-corners'.*profile paper"):
        ho.split_methods(("paper:pecan-no-corners",))
    assert ho.set_file(ho.DEFAULT_DIR, "robot-arm", "paper").as_posix() == "results/heldout/paper/robot_arm.csv"


GOOD = {"task_accuracy": 1.0, "monotonicity": 0.8, "inconsistency": 0.3, "decoded_agreement": 0.95,
        "decoded_monotonicity": 0.92}


def test_goal_marks_follow_the_declared_goals() -> None:
    worse = {"task_accuracy": 1.0, "monotonicity": 0.5, "inconsistency": 0.5, "decoded_agreement": 0.2,
             "decoded_monotonicity": 0.6}
    assert ho.goal_marks(GOOD, worse) == []
    assert ho.goal_marks({**GOOD, "task_accuracy": 0.95}, {**worse, "task_accuracy": 0.9}) == []  # threshold met
    assert ho.goal_marks({**GOOD, "task_accuracy": 0.95}, worse) == ["paper preset"]  # preset's 1.0 is better
    assert ho.goal_marks({**GOOD, "monotonicity": 0.69}, worse) == ["monotonicity"]
    assert ho.goal_marks({**GOOD, "decoded_agreement": 0.89}, worse) == ["dec. agreement"]
    # worse than the preset on one metric (inconsistency higher), or nowhere strictly better
    assert ho.goal_marks(GOOD, {**worse, "inconsistency": 0.2}) == ["paper preset"]
    assert ho.goal_marks(GOOD, dict(GOOD)) == ["paper preset"]
    assert ho.goal_marks(GOOD, None) == ["no paper preset"]
    # an env without a measure: the decoded goals do not apply
    no_measure = {**GOOD, "decoded_agreement": math.nan, "decoded_monotonicity": math.nan}
    assert ho.goal_marks(no_measure, worse) == []
    assert ho.goal_marks({**GOOD, "task_accuracy": math.nan}, worse) == ["task acc."]


def _invoke(*args: str):
    return CliRunner().invoke(app, ["benchmark", "--heldout", *args])


def test_the_command_trains_reads_and_marks_the_goals(tmp_path) -> None:
    base = ["--sets", "reach-3", "--max-steps", "5", "--methods", "pecan,paper:pecan", "--out", str(tmp_path)]
    res = _invoke(*base, "--runs", "1", "--markdown")
    assert res.exit_code == 0, res.output
    header = next(line for line in res.output.splitlines() if line.startswith("| set"))
    assert [c.strip() for c in header.strip("|").split("|")] == ho.HEADERS
    assert ho.HEADERS == ["set", "method", "n", "task acc. ≥ 0.95 (floor)", "monotonicity ≥ 0.7 (floor)",
                          "inconsistency (floor)", "dec. agreement ≥ 0.9 (floor)",
                          "dec. monotonicity ≥ 0.9 (floor)", "goals"]
    for profile in ("ours", "paper"):  # ordinary benchmark files with their sidecars
        out = ho.set_file(tmp_path, "reach-3", profile)
        side = json.loads(out.with_suffix(".json").read_text())
        assert side["config"]["base_seed"] == 100 and side["config"]["profile"] == profile
        with out.open() as fh:
            assert {r["seed"] for r in csv.DictReader(fh)} == {"100"}

    frame = ho.heldout_frame(("reach-3",), 1, tmp_path, ("pecan", "paper:pecan"))
    assert frame["method"].tolist() == ["pecan", "paper:pecan"] and frame["n"].tolist() == [1, 1]
    for _, row in frame.iterrows():
        for g in ho.GOALS:
            assert 0.0 <= row[g.metric + "_floor"] and math.isfinite(row[g.metric])
            if g.threshold is not None:
                assert row[g.metric + "_ok"] == (row[g.metric] >= g.threshold)
    pecan, preset = frame.iloc[0], frame.iloc[1]
    missed = ho.goal_marks({g.metric: pecan[g.metric] for g in ho.GOALS}, {g.metric: preset[g.metric] for g in ho.GOALS})
    assert pecan["goals"] == ("met" if not missed else "missed: " + ", ".join(missed))
    assert preset["goals"] == ""
    row = next(line for line in res.output.splitlines() if line.startswith("| reach-3 (held-out family) | pecan "))
    assert row.rstrip(" |").endswith(pecan["goals"])
    assert f"{pecan['task_accuracy']:.3f} {'✓' if pecan['task_accuracy_ok'] else '✗'} " \
           f"({pecan['task_accuracy_floor']:.3f})" in row

    # --no-train reads as they are; --runs 2 then trains one more seed for each method
    res = _invoke(*base, "--runs", "2", "--no-train", "--markdown")
    assert res.exit_code == 0 and "| reach-3 (held-out family) | pecan | 1 |" in res.output
    res = _invoke(*base, "--runs", "2", "--markdown")
    assert res.exit_code == 0, res.output
    assert "| reach-3 (held-out family) | pecan | 2 |" in res.output
    assert "| reach-3 (held-out family) | paper:pecan | 2 |" in res.output
    # fewer runs than a file holds: nothing is trained, the first run is read
    before = ho.set_file(tmp_path, "reach-3", "ours").read_text()
    res = _invoke(*base, "--runs", "1", "--markdown")
    assert res.exit_code == 0 and "| reach-3 (held-out family) | pecan | 1 |" in res.output
    assert ho.set_file(tmp_path, "reach-3", "ours").read_text() == before
    assert json.loads(ho.set_file(tmp_path, "reach-3", "ours").with_suffix(".json").read_text())["config"]["runs"] == 2


def test_the_preset_can_live_in_its_own_folder(tmp_path) -> None:
    """--preset-dir: a new default's rows in their own --out, the preset's files in another
    folder (results/heldout/paper), trained and read there."""
    rows, preset = tmp_path / "rows", tmp_path / "preset"
    res = _invoke("--sets", "reach-3", "--max-steps", "5", "--methods", "pecan,paper:pecan", "--out", str(rows),
                  "--preset-dir", str(preset), "--runs", "1", "--markdown")
    assert res.exit_code == 0, res.output
    assert ho.set_file(rows, "reach-3", "paper", preset) == preset / "reach_3.csv"
    assert (rows / "reach_3.csv").is_file() and (preset / "reach_3.csv").is_file() and not (rows / "paper").exists()
    assert "| reach-3 (held-out family) | paper:pecan | 1 |" in res.output
    beside = ho.heldout_frame(("reach-3",), 1, rows, ("pecan", "paper:pecan"), preset_dir=preset)
    alone = ho.heldout_frame(("reach-3",), 1, rows, ("pecan", "paper:pecan"))
    assert beside["n"].tolist() == [1, 1] and alone["n"].tolist() == [1, 0]
    assert "no paper preset" in alone["goals"].iloc[0] and "no paper preset" not in beside["goals"].iloc[0]
    res = CliRunner().invoke(app, ["benchmark", "--preset-dir", str(preset)])
    assert res.exit_code == 1 and "--preset-dir only apply with --heldout" in res.output


def test_a_set_without_files_is_shown_not_run(tmp_path) -> None:
    frame = ho.heldout_frame(("reach-2",), 20, tmp_path, ("pecan", "paper:pecan"))
    assert frame["n"].tolist() == [0, 0] and frame["goals"].tolist() == ["not run", "not run"]
    assert frame["task_accuracy_floor"].between(0.4, 0.7).all()  # the floor is there without runs
    assert "| reach-2 (held-out family) | pecan | 0 | — | — | — | — | — | not run |" in ho.markdown(frame)


def test_options_that_do_not_apply_are_refused(tmp_path) -> None:
    res = _invoke("--env", "driving", "--out", str(tmp_path))
    assert res.exit_code == 1 and "--env do not apply with --heldout" in res.output
    res = _invoke("--sets", "venus", "--out", str(tmp_path))
    assert res.exit_code == 1 and "valid sets: driving" in res.output
    res = CliRunner().invoke(app, ["benchmark", "--sets", "reach-3", "--no-train"])
    assert res.exit_code == 1 and "--sets, --no-train only apply with --heldout" in res.output


def test_the_default_comparisons_name_methods_of_their_profile() -> None:
    """The one list the CLI and the held-out table train by default (study.benchmark.defaults)
    names only methods that exist in that profile, and the held-out table adds the paper preset."""
    from pecan.methods import PROFILES
    from study.benchmark import heldout
    from study.benchmark.defaults import DEFAULT_COMPARISON
    from study.cli.benchmark_cmd import PROFILE_METHODS

    for profile, names in DEFAULT_COMPARISON.items():
        assert set(names) <= set(PROFILES[profile]), profile
        assert PROFILE_METHODS[profile].split(",") == list(names)
    assert heldout.DEFAULT_METHODS == DEFAULT_COMPARISON["ours"] + ("paper:pecan",)


_C_BANNER = (
    "import ctypes, sys\n"
    "from study.cli.common import stdout_to_stderr\n"
    "with stdout_to_stderr():\n"
    "    ctypes.CDLL(None).printf(b'C banner\\n')\n"
    "    print('python chatter')\n"
    "print('| table |')\n"
)


def test_stdout_to_stderr_moves_c_and_python_output_off_stdout() -> None:
    import subprocess
    import sys

    # a pipe, as when the markdown is redirected: the C printf is buffered until flushed
    res = subprocess.run([sys.executable, "-c", _C_BANNER], capture_output=True, text=True, timeout=60, check=True)
    assert res.stdout == "| table |\n"
    assert "C banner" in res.stderr and "python chatter" in res.stderr


@pytest.mark.slow
def test_markdown_on_stdout_is_only_the_table_with_pybullet_loaded(tmp_path) -> None:
    """robot-arm's floors build its demos with pybullet (its build-time banner): stdout is the table."""
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-c", "from study.cli import main; main()", "benchmark", "--heldout", "--sets", "robot-arm",
         "--methods", "pecan", "--runs", "1", "--no-train", "--markdown", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=240, check=True)
    lines = res.stdout.splitlines()
    assert lines[0].startswith("| set | method | n |") and all(line.startswith("|") for line in lines)
    assert "| robot-arm (seen) | pecan | 0 |" in res.stdout
