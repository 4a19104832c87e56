"""`pecan-study benchmark`: bad input gives one-line errors naming the valid choices."""

from __future__ import annotations

from typer.testing import CliRunner

from study.cli import app


def _run(*args: str):
    return CliRunner().invoke(app, ["benchmark", *args])


def test_unknown_env_lists_the_valid_ones(tmp_path) -> None:
    res = _run("--env", "mars", "--out", str(tmp_path / "x.csv"))
    assert res.exit_code == 1
    assert "unknown env 'mars'; valid envs: driving" in res.output


def test_unknown_method_lists_the_valid_ones(tmp_path) -> None:
    res = _run("--methods", "pecan,foo", "--out", str(tmp_path / "x.csv"))
    assert res.exit_code == 1
    assert "unknown method 'foo'; valid methods: pecan, pecan-paper, pecan-no-corners, pecan-measured, ours-l, ours-x, segma, jointvae-low, jointvae-high" in res.output


def test_existing_file_from_other_arguments_is_refused_without_force(tmp_path) -> None:
    out = tmp_path / "x.csv"
    out.write_text("env,method,run,seed,metric,value\n")
    res = _run("--out", str(out), "--runs", "2")
    assert res.exit_code == 1
    assert "without its sidecar" in res.output and "--force" in res.output
    assert out.read_text() == "env,method,run,seed,metric,value\n"


def test_bad_sweep_lists_are_named(tmp_path) -> None:
    res = _run("--style-dims", "1,x", "--out", str(tmp_path / "x.csv"))
    assert res.exit_code == 1 and "--style-dims must be comma-separated integers" in res.output


def test_unknown_profile_and_a_method_outside_the_paper_profile_are_named(tmp_path) -> None:
    res = _run("--profile", "mine", "--out", str(tmp_path / "x.csv"))
    assert res.exit_code == 1 and "--profile must be one of ours, paper; got 'mine'" in res.output
    res = _run("--profile", "paper", "--methods", "pecan,pecan-paper", "--out", str(tmp_path / "x.csv"))
    assert res.exit_code == 1
    assert "unknown method 'pecan-paper'; valid methods: pecan, ours-l, ours-x, segma, jointvae-low, " \
           "jointvae-high (profile paper)" in res.output


def test_paper_profile_writes_to_its_own_folder_by_default() -> None:
    from study.benchmark.cli_support import default_out

    assert str(default_out("driving", "paper")) == "results/paper/driving.csv"
    assert str(default_out("driving", "ours")) == "results/driving.csv"
    # the committed files' stems, which the claims' reader matches (polynomial_4, robot_arm)
    assert str(default_out("polynomial-4", "paper")) == "results/paper/polynomial_4.csv"
    assert str(default_out("robot-arm", "ours")) == "results/robot_arm.csv"
