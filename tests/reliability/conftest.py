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


def _load_by_path(name: str, path: Path):  # noqa: ANN202 - a module
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


ROOT = Path(__file__).resolve().parents[2]
PG = _load_by_path("pecan_db_pg_fixture", ROOT / "tests" / "db" / "conftest.py")  # the throwaway cluster


@pytest.fixture(scope="module")
def deploy_pg():  # noqa: ANN201 - the PgServer
    """A PostgreSQL server for the deployment tests (PECAN_TEST_PG_URL, else a throwaway
    cluster); tests make their own databases on it with `create_database()`."""
    import os

    external = os.environ.get("PECAN_TEST_PG_URL")
    if external:
        yield PG.PgServer(external)
        return
    bin_dir = PG.find_pg_bin()
    if bin_dir is None:
        PG.postgres_missing()
    cluster = PG.PgCluster(bin_dir)
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture()
def clean_env(monkeypatch: pytest.MonkeyPatch) -> dict:
    """os.environ without any PECAN_STUDY_* variable (for subprocesses that configure their own)."""
    import os

    return {k: v for k, v in os.environ.items() if not k.startswith("PECAN_STUDY_")}
