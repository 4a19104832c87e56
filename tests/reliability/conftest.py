"""Fixtures of the reliability suite: the whole `pecan-study` CLI and one-line-error checks."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

Result = tuple[int, str, str]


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
