"""Import recorded (e.g. kinesthetic) arm demonstrations from CSV or NPZ and resample them.

CSV: a header `t,q1,q2,q3,q4,q5,q6` (`time` or `t_s` for the first column and `joint1`..`joint6`
for the others are accepted too), then one sample per line: time in s, joint positions in rad.
Rows in CSV messages are line numbers of the file (the header is row 1).
NPZ: arrays `t` (n,) in s and `q` (n, 6) in rad; rows in messages are array indices (0-based).
Checks: column names and joint count, at least 2 samples, finite numbers, strictly increasing
time, xArm6 joint limits. The path is then resampled to N_STEPS rows, equally spaced in time,
by linear interpolation per joint.

Size caps (checked before parsing): a file of at most MAX_IMPORT_BYTES (16 MB; for an NPZ also
the uncompressed size of its arrays) and at most MAX_SAMPLES (100,000) samples, e.g. 100 s at
1 kHz or 16 min at 100 Hz. Every problem (a file that is not UTF-8 text, a damaged or truncated
NPZ, pickled arrays, ...) raises ValueError naming the file and the reason.
"""

from __future__ import annotations

import csv
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study.envs.robot import N_STEPS
from study.envs.robot_scene import JOINT_LOWER, JOINT_UPPER, N_JOINTS

TIME_NAMES = ("t", "time", "t_s")
JOINT_NAME_SETS = (
    tuple(f"q{i}" for i in range(1, N_JOINTS + 1)),
    tuple(f"joint{i}" for i in range(1, N_JOINTS + 1)),
)
LIMIT_SLACK_RAD = 1e-3  # recorded encoders may sit a hair past the URDF limit
MAX_IMPORT_BYTES = 16 * 1024 * 1024  # file size (NPZ: also the uncompressed arrays)
MAX_SAMPLES = 100_000


@dataclass(frozen=True)
class RecordedDemo:
    """A validated, resampled recording: `joints` (n_steps, 6) rad; `duration_s` of the original."""

    joints: np.ndarray
    duration_s: float
    n_samples: int
    source: str


def _read_csv(path: Path) -> tuple[np.ndarray, np.ndarray, int]:
    """(t, q, first data row number) from a CSV file; ValueError naming file, row and column."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            rows = []
            for row in csv.reader(fh):
                rows.append(row)
                if len(rows) > MAX_SAMPLES + 1:
                    raise ValueError(
                        f"{path}: more than {MAX_SAMPLES} samples; the import limit is {MAX_SAMPLES}"
                    )
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a UTF-8 text CSV file (undecodable byte at offset {exc.start})") from None
    except csv.Error as exc:
        raise ValueError(f"{path}: not a readable CSV file ({exc})") from None
    if not rows:
        raise ValueError(f"{path}: the file is empty")
    header = [h.strip().lower() for h in rows[0]]
    n_joint_cols = len(header) - 1
    if n_joint_cols != N_JOINTS:
        raise ValueError(
            f"{path} row 1: {n_joint_cols} joint columns, the xArm6 has {N_JOINTS} "
            f"(expected header t,{','.join(JOINT_NAME_SETS[0])})"
        )
    if header[0] not in TIME_NAMES or tuple(header[1:]) not in JOINT_NAME_SETS:
        raise ValueError(
            f"{path} row 1: unexpected columns {','.join(header)}; expected "
            f"t,{','.join(JOINT_NAME_SETS[0])}"
        )
    values = []
    for line_no, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise ValueError(f"{path} row {line_no}: {len(row)} values, expected {len(header)}")
        parsed = []
        for name, cell in zip(header, row):
            try:
                parsed.append(float(cell))
            except ValueError:
                raise ValueError(
                    f"{path} row {line_no}: {cell.strip()!r} in column {name} is not a number"
                ) from None
        values.append((line_no, parsed))
    lines = np.array([ln for ln, _ in values], dtype=int)
    data = np.array([v for _, v in values], dtype=float).reshape(-1, len(header))
    return data[:, 0], data[:, 1:], lines


def _check_npz_members(path: Path) -> None:
    """ValueError unless `path` is a readable zip whose members fit MAX_IMPORT_BYTES uncompressed."""
    try:
        with zipfile.ZipFile(path) as zf:
            total = sum(info.file_size for info in zf.infolist())
    except (zipfile.BadZipFile, EOFError, OSError) as exc:
        raise ValueError(f"{path}: not a readable .npz file (damaged or truncated: {exc})") from None
    if total > MAX_IMPORT_BYTES:
        raise ValueError(
            f"{path}: the arrays are {total} bytes uncompressed; the import limit is {MAX_IMPORT_BYTES}"
        )


def _read_npz(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    _check_npz_members(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("t", "q") if k not in z.files]
            if missing:
                raise ValueError(
                    f"{path}: missing array(s) {', '.join(missing)}; has {', '.join(z.files) or 'none'}"
                )
            t, q = np.asarray(z["t"], dtype=float), np.asarray(z["q"], dtype=float)
    except ValueError as exc:
        if str(exc).startswith(str(path)):
            raise
        # pickled (object) arrays, a malformed array header, values that are not numbers
        raise ValueError(f"{path}: not a readable .npz file ({' '.join(str(exc).split())})") from None
    except Exception as exc:  # noqa: BLE001 (numpy raises BadZipFile, EOFError, TokenError, ...)
        raise ValueError(
            f"{path}: not a readable .npz file (damaged array data: {type(exc).__name__}: {exc})"
        ) from None
    if len(t) > MAX_SAMPLES:
        raise ValueError(f"{path}: {len(t)} samples; the import limit is {MAX_SAMPLES}")
    if t.ndim != 1 or q.ndim != 2 or len(t) != len(q):
        raise ValueError(f"{path}: expected t (n,) and q (n, {N_JOINTS}); got {t.shape} and {q.shape}")
    if q.shape[1] != N_JOINTS:
        raise ValueError(f"{path}: q has {q.shape[1]} joint columns, the xArm6 has {N_JOINTS}")
    return t, q, np.arange(len(t))


def validate_recording(t: np.ndarray, q: np.ndarray, rows: np.ndarray, source: str) -> None:
    """Raise ValueError naming `source` and the row for NaN, non-monotone time or joint limits.

    The first offending row is reported (checks in the order: time finite, joints finite, time
    increasing, joint limits).
    """
    if len(t) < 2:
        raise ValueError(f"{source}: {len(t)} sample(s); a demonstration needs at least 2")
    with np.errstate(invalid="ignore"):
        bad_t = ~np.isfinite(t)
        bad_q = ~np.isfinite(q).all(axis=1)
        back = np.zeros(len(t), dtype=bool)
        back[1:] = ~(t[1:] > t[:-1]) & ~bad_t[1:] & ~bad_t[:-1]
        out = (q < JOINT_LOWER - LIMIT_SLACK_RAD) | (q > JOINT_UPPER + LIMIT_SLACK_RAD)
    problem = bad_t | bad_q | back | out.any(axis=1)
    if not problem.any():
        return
    k = int(np.argmax(problem))
    row = f"{source} row {rows[k]}"
    if bad_t[k]:
        raise ValueError(f"{row}: time is not a finite number")
    if bad_q[k]:
        j = int(np.flatnonzero(~np.isfinite(q[k]))[0])
        raise ValueError(f"{row}: q{j + 1} is not a finite number")
    if back[k]:
        raise ValueError(f"{row}: time {t[k]:g} s is not after the previous sample's {t[k - 1]:g} s")
    j = int(np.flatnonzero(out[k])[0])
    raise ValueError(
        f"{row}: q{j + 1} = {q[k, j]:.4f} rad is outside the joint limits "
        f"[{JOINT_LOWER[j]:.4f}, {JOINT_UPPER[j]:.4f}]"
    )


def resample(t: np.ndarray, q: np.ndarray, n_steps: int = N_STEPS) -> np.ndarray:
    """Joint positions at `n_steps` times equally spaced from t[0] to t[-1] (linear interpolation)."""
    grid = np.linspace(t[0], t[-1], n_steps)
    out = np.column_stack([np.interp(grid, t, q[:, j]) for j in range(q.shape[1])])
    return np.clip(out, JOINT_LOWER, JOINT_UPPER)


def load_recorded_demo(path: str | Path, n_steps: int = N_STEPS) -> RecordedDemo:
    """Read, validate and resample a recorded demonstration (.csv or .npz)."""
    path = Path(path)
    try:
        if not path.is_file():
            raise ValueError(f"{path}: no such file")
        size = path.stat().st_size
    except OSError as exc:  # e.g. a name longer than the file system allows
        raise ValueError(f"{path}: {exc.strerror or exc}") from None
    if size > MAX_IMPORT_BYTES:
        raise ValueError(f"{path}: the file is {size} bytes; the import limit is {MAX_IMPORT_BYTES}")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        t, q, rows = _read_csv(path)
    elif suffix == ".npz":
        t, q, rows = _read_npz(path)
    else:
        raise ValueError(f"{path}: unsupported file type {suffix!r}; use .csv or .npz")
    validate_recording(t, q, rows, str(path))
    return RecordedDemo(resample(t, q, n_steps), float(t[-1] - t[0]), len(t), str(path))


def write_recorded_csv(path: str | Path, t: np.ndarray, q: np.ndarray) -> Path:
    """Write a recording in the CSV import format (t in s, q1..q6 in rad)."""
    path = Path(path)
    header = "t," + ",".join(JOINT_NAME_SETS[0])
    np.savetxt(path, np.column_stack([t, q]), delimiter=",", header=header, comments="", fmt="%.9g")
    return path
