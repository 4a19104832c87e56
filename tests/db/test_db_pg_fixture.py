"""The PostgreSQL fixture: skipped with a reason without server binaries, failing under CI=true."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
TEST = f"{HERE / 'test_db_session_setup.py'}::test_migrations_match_the_models"


def test_missing_postgres_handling(pg_missing_handler, monkeypatch, tmp_path: Path) -> None:
    postgres_missing, find_pg_bin = pg_missing_handler
    monkeypatch.setenv("PECAN_PG_BIN", str(tmp_path / "none"))
    assert find_pg_bin() is None  # an explicit PECAN_PG_BIN is the only place looked at
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no PostgreSQL server binaries"):
        postgres_missing()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI=true: PostgreSQL tests must run"):
        postgres_missing()


@pytest.mark.slow
def test_missing_postgres_skips_locally_and_fails_in_ci(tmp_path: Path) -> None:
    """End to end, in a nested pytest run."""
    base = {k: v for k, v in os.environ.items()
            if k not in ("PECAN_TEST_PG_URL", "CI", "PYTEST_XDIST_WORKER", "PYTEST_ADDOPTS")}
    base["PECAN_PG_BIN"] = str(tmp_path / "no-postgres-here")
    cmd = [sys.executable, "-m", "pytest", TEST, "-p", "no:xdist", "-p", "no:cacheprovider",
           "-q", "-rs", f"--rootdir={HERE.parents[1]}"]
    local = subprocess.Popen(cmd, env=base, cwd=tmp_path, stdout=subprocess.PIPE, text=True)
    ci = subprocess.Popen(cmd, env={**base, "CI": "true"}, cwd=tmp_path, stdout=subprocess.PIPE,
                          text=True)
    local_out, _ = local.communicate(timeout=300)
    ci_out, _ = ci.communicate(timeout=300)
    assert local.returncode == 0, local_out
    assert "1 passed, 1 skipped" in local_out and "no PostgreSQL server binaries" in local_out
    assert ci.returncode != 0, ci_out
    assert "CI=true: PostgreSQL tests must run" in ci_out and "1 passed" in ci_out
