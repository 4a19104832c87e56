"""Fixtures of the reliability suite: the whole `pecan-study` CLI, one-line-error checks, and the
study suite's fakes (tests/study/fakes.py) importable as `study_fakes`, loaded by path as
tests/study/conftest.py does (the tests are not a package)."""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

Result = tuple[int, str, str]
FAKES_PATH = Path(__file__).resolve().parents[1] / "study" / "fakes.py"

if "study_fakes" not in sys.modules:
    _spec = importlib.util.spec_from_file_location("study_fakes", FAKES_PATH)
    _module = importlib.util.module_from_spec(_spec)
    sys.modules["study_fakes"] = _module
    _spec.loader.exec_module(_module)


@pytest.fixture(scope="session")
def run() -> Callable[..., Result]:
    """run(*args) -> (exit code, stdout, stderr) of the full command line (`study.cli.app`)."""
    from study.cli import app

    def invoke(*args: object) -> Result:
        result = CliRunner().invoke(app, [str(a) for a in args])
        return result.exit_code, result.stdout, result.stderr

    return invoke


@pytest.fixture(scope="session")
def one_line_error() -> Callable[[Result, str], str]:
    """check(result, needle): exit status 1, exactly one `error: ...` line on stderr containing
    `needle`, no traceback; returns the line."""

    def check(result: Result, needle: str) -> str:
        code, out, err = result
        assert code == 1, (code, out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), err
        assert needle in lines[0], lines[0]
        assert "Traceback" not in out + err
        return lines[0]

    return check


@pytest.fixture()
def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'study.sqlite'}"
