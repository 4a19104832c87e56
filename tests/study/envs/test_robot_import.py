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


HEADER = "t,q1,q2,q3,q4,q5,q6\n"
OK_ROW = "0,0,0,-1,0,1,0\n"
CSV_CASES = {
    "wrong columns": ("time,a,b,c,d,e,f\n" + OK_ROW, r" row 1: unexpected columns time,a,b"),
    "joint count": ("t,q1,q2,q3,q4,q5,q6,q7\n0,0,0,0,0,0,0,0\n", r" row 1: 7 joint columns, the xArm6 has 6"),
    "nan": (HEADER + OK_ROW + "0.1,0,nan,-1,0,1,0\n", r" row 3: q2 is not a finite number"),
    "not a number": (HEADER + OK_ROW + "0.1,0,x,-1,0,1,0\n", r" row 3: 'x' in column q2 is not a number"),
    "short row": (HEADER + "0,0,0\n", r" row 2: 3 values, expected 7"),
    "time repeats": (HEADER + OK_ROW + "0.2" + OK_ROW[1:] + "0.2" + OK_ROW[1:],
                     r" row 4: time 0\.2 s is not after .* 0\.2 s"),
    "time goes back": (HEADER + "1" + OK_ROW[1:] + OK_ROW, r" row 3: time 0 s is not after .* 1 s"),
    "out of limits": (HEADER + OK_ROW + "0.1,0,0,0.5,0,1,0\n", r" row 3: q3 = 0\.5000 rad is outside"),
    "too short": (HEADER + OK_ROW, r": 1 sample\(s\); a demonstration needs at least 2"),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_bad_csv_is_refused_naming_file_and_row(tmp_path: Path, case: str) -> None:
    text, message = CSV_CASES[case]
    with pytest.raises(ValueError, match=r"demo\.csv" + message):
        load_recorded_demo(_csv(tmp_path, text))


NPZ_CASES = {
    "joint count": ({"t": np.arange(3.0), "q": np.zeros((3, 7))}, r": q has 7 joint columns"),
    "nan": ({"t": np.arange(3.0), "q": np.where(np.eye(3, 6) > 0, np.nan, -0.5)}, r" row 0: q1"),
    "time": ({"t": np.array([0.0, 2.0, 1.0]), "q": np.full((3, 6), -0.5)}, r" row 2: time 1 s"),
    "keys": ({"time": np.arange(3.0)}, r": missing array\(s\) t, q"),
}


@pytest.mark.parametrize("case", sorted(NPZ_CASES))
def test_bad_npz_is_refused_naming_file_and_row(tmp_path: Path, case: str) -> None:
    arrays, message = NPZ_CASES[case]
    np.savez(tmp_path / "rec.npz", **arrays)
    with pytest.raises(ValueError, match=r"rec\.npz" + message):
        load_recorded_demo(tmp_path / "rec.npz")


def test_missing_and_unknown_files(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no such file"):
        load_recorded_demo(tmp_path / "absent.csv")
    (tmp_path / "demo.txt").write_text("x")
    with pytest.raises(ValueError, match="unsupported file type '.txt'"):
        load_recorded_demo(tmp_path / "demo.txt")
