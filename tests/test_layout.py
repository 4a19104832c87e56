"""The package layout of SPEC §7: libraries do not import the app, the database or each other wrongly."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# package -> top-level project packages it must never import
FORBIDDEN = {
    "pecan": {"study", "db", "analysis", "surveys", "aprel_baseline"},
    "aprel_baseline": {"study", "db", "analysis", "surveys", "pecan"},
    "surveys": {"study", "db", "analysis", "pecan", "aprel_baseline"},
    "db": {"study", "analysis", "pecan", "aprel_baseline", "surveys"},
    "analysis": {"study", "pecan", "aprel_baseline"},
}


def _imported_top_levels(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_point_one_way(package: str) -> None:
    offenders = []
    for path in (ROOT / package).rglob("*.py"):
        bad = _imported_top_levels(path) & FORBIDDEN[package]
        if bad:
            offenders.append(f"{path.relative_to(ROOT)} imports {sorted(bad)}")
    assert not offenders, "\n".join(offenders)


def test_cli_help_lists_commands() -> None:
    from typer.testing import CliRunner

    from study.cli import app

    result = CliRunner().invoke(app, ["--help"])
    assert result.exit_code == 0, result.output
    assert "data" in result.output
