"""Importing recorded arm demonstrations: validation names file and row; resampling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from study.envs import robot as R
from study.envs.robot_import import load_recorded_demo, write_recorded_csv


def _recording(n: int = 57) -> tuple[np.ndarray, np.ndarray]:
    """A demo played at an uneven sampling rate, like an encoder log."""
    demo = R.generate_demo("pour_coffee", 36.0)
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.05, 0.15, n))
    u = (t - t[0]) / (t[-1] - t[0]) * (len(demo) - 1)
    q = np.column_stack([np.interp(u, np.arange(len(demo)), demo[:, j]) for j in range(6)])
    return t, q


def _csv(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "demo.csv"
    path.write_text(text, encoding="utf-8")
    return path


def test_csv_round_trip_resamples_to_n_steps(tmp_path: Path) -> None:
    t, q = _recording()
    demo = load_recorded_demo(write_recorded_csv(tmp_path / "rec.csv", t, q))
    assert demo.joints.shape == (R.N_STEPS, 6)
    assert demo.n_samples == len(t)
    assert demo.duration_s == pytest.approx(t[-1] - t[0], rel=1e-6)
    np.testing.assert_allclose(demo.joints[0], q[0], atol=1e-6)
    np.testing.assert_allclose(demo.joints[-1], q[-1], atol=1e-6)
    assert abs(R.measure_style(demo.joints, "pour_coffee") - 36.0) < 1.5
    assert R.task_error(demo.joints, "pour_coffee") < 0.5


def test_npz_import(tmp_path: Path) -> None:
    t, q = _recording()
    np.savez(tmp_path / "rec.npz", t=t, q=q)
    demo = load_recorded_demo(tmp_path / "rec.npz", n_steps=30)
    assert demo.joints.shape == (30, 6)


def test_wrong_columns_are_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"demo\.csv row 1: unexpected columns time,a,b"):
        load_recorded_demo(_csv(tmp_path, "time,a,b,c,d,e,f\n0,0,0,0,0,0,0\n"))


def test_wrong_joint_count_is_named(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"demo\.csv row 1: 7 joint columns, the xArm6 has 6"):
        load_recorded_demo(_csv(tmp_path, "t,q1,q2,q3,q4,q5,q6,q7\n0,0,0,0,0,0,0,0\n"))
    np.savez(tmp_path / "seven.npz", t=np.arange(3.0), q=np.zeros((3, 7)))
    with pytest.raises(ValueError, match=r"seven\.npz: q has 7 joint columns"):
        load_recorded_demo(tmp_path / "seven.npz")


def test_nan_is_named_with_file_and_row(tmp_path: Path) -> None:
    text = "t,q1,q2,q3,q4,q5,q6\n0,0,0,-1,0,1,0\n0.1,0,nan,-1,0,1,0\n"
    with pytest.raises(ValueError, match=r"demo\.csv row 3: q2 is not a finite number"):
        load_recorded_demo(_csv(tmp_path, text))
    np.savez(tmp_path / "nan.npz", t=np.arange(3.0), q=np.where(np.eye(3, 6) > 0, np.nan, 0.0) - 0.5)
    with pytest.raises(ValueError, match=r"nan\.npz row 0: q1"):
        load_recorded_demo(tmp_path / "nan.npz")


def test_non_numbers_and_short_rows_are_named(tmp_path: Path) -> None:
    text = "t,q1,q2,q3,q4,q5,q6\n0,0,0,-1,0,1,0\n0.1,0,x,-1,0,1,0\n"
    with pytest.raises(ValueError, match=r"row 3: 'x' in column q2 is not a number"):
        load_recorded_demo(_csv(tmp_path, text))
    with pytest.raises(ValueError, match=r"row 2: 3 values, expected 7"):
        load_recorded_demo(_csv(tmp_path, "t,q1,q2,q3,q4,q5,q6\n0,0,0\n"))


def test_non_monotone_time_is_named(tmp_path: Path) -> None:
    text = "t,q1,q2,q3,q4,q5,q6\n0,0,0,-1,0,1,0\n0.2,0,0,-1,0,1,0\n0.2,0,0,-1,0,1,0\n"
    with pytest.raises(ValueError, match=r"demo\.csv row 4: time 0\.2 s is not after .* 0\.2 s"):
        load_recorded_demo(_csv(tmp_path, text))


def test_out_of_limits_is_named(tmp_path: Path) -> None:
    text = "t,q1,q2,q3,q4,q5,q6\n0,0,0,-1,0,1,0\n0.1,0,0,0.5,0,1,0\n"
    with pytest.raises(ValueError, match=r"demo\.csv row 3: q3 = 0\.5000 rad is outside"):
        load_recorded_demo(_csv(tmp_path, text))


def test_too_short_missing_and_unknown_files(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="at least 2"):
        load_recorded_demo(_csv(tmp_path, "t,q1,q2,q3,q4,q5,q6\n0,0,0,-1,0,1,0\n"))
    with pytest.raises(ValueError, match="no such file"):
        load_recorded_demo(tmp_path / "absent.csv")
    (tmp_path / "demo.txt").write_text("x")
    with pytest.raises(ValueError, match="unsupported file type '.txt'"):
        load_recorded_demo(tmp_path / "demo.txt")
    np.savez(tmp_path / "keys.npz", time=np.arange(3.0))
    with pytest.raises(ValueError, match=r"keys\.npz: missing array\(s\) t, q"):
        load_recorded_demo(tmp_path / "keys.npz")
