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
    # the one atomic file write, used by every package below: it imports none of them
    "atomic_files": {"study", "db", "analysis", "pecan", "surveys", "aprel_baseline"},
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


def _imported_modules(path: Path) -> set[str]:
    """Every module name a file imports (absolute imports, at any depth of the file)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


# the session engine plans from db values; storage, model loading and the app stay outside it
ENGINE_FORBIDDEN = ("sqlalchemy", "db.models", "study.models", "study.app", "streamlit")


def test_the_engine_runs_no_queries_and_loads_no_models() -> None:
    offenders = []
    for path in sorted((ROOT / "study" / "engine").rglob("*.py")):
        bad = sorted(n for n in _imported_modules(path) if any(n == f or n.startswith(f + ".") for f in ENGINE_FORBIDDEN))
        if bad:
            offenders.append(f"{path.relative_to(ROOT)} imports {bad}")
    assert not offenders, "\n".join(offenders)


def test_the_layout_check_sees_a_forbidden_import(tmp_path: Path) -> None:
    """The check above is not vacuous: it sees an import inside a function."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from sqlalchemy.orm import Session\n    import study.models.cache\n")
    names = _imported_modules(probe)
    assert "sqlalchemy.orm" in names and "study.models.cache" in names


# storage behind one door: only `db` speaks SQL (the app, the engine and the CLI get plain values)
SQL_PACKAGES = ("sqlalchemy", "alembic", "psycopg", "sqlite3")
SQL_FREE = ("study", "analysis", "surveys", "pecan", "aprel_baseline", "benchmarks", "scripts")
# files that may, and why (nothing of the study's data)
SQL_EXEMPT = {"scripts/run_servers.py": "creates its throwaway PostgreSQL cluster's empty database"}


def sql_imports(path: Path) -> list[str]:
    """The database libraries `path` imports (at any depth of the file), sorted."""
    return sorted(n for n in _imported_modules(path) if n.split(".")[0] in SQL_PACKAGES)


def test_only_db_imports_the_database_libraries() -> None:
    offenders = []
    for package in SQL_FREE:
        for path in sorted((ROOT / package).rglob("*.py")):
            bad = sql_imports(path)
            if bad and str(path.relative_to(ROOT)) not in SQL_EXEMPT:
                offenders.append(f"{path.relative_to(ROOT)} imports {bad}")
    assert not offenders, "\n".join(offenders)


def test_the_sql_check_fails_on_a_planted_import(tmp_path: Path) -> None:
    """A module of the app that imported SQLAlchemy (as auth.py did, inside a function) is seen."""
    probe = tmp_path / "auth.py"
    probe.write_text("def problem():\n    from sqlalchemy.exc import SQLAlchemyError\n    return SQLAlchemyError\n")
    assert sql_imports(probe) == ["sqlalchemy.exc", "sqlalchemy.exc.SQLAlchemyError"]
    probe.write_text("from db.errors import DatabaseError\n")
    assert sql_imports(probe) == []


def test_storage_is_one_module_per_job() -> None:
    """`db/repository.py` (1.2k lines, six jobs) is gone; every module of `db` stays small."""
    assert not (ROOT / "db" / "repository.py").exists()
    long = {p.name: n for p in (ROOT / "db").glob("*.py") if (n := len(p.read_text().splitlines())) > 600}
    assert not long, long


def test_private_names_are_not_imported_across_modules() -> None:
    """A module's `_private` helpers stay inside it (e.g. robot_render used robot._spec)."""
    offenders = []
    for package in ("study", "db"):  # (analysis/group_tests.py imports analysis.stats._groups)
        for path in (ROOT / package).rglob("*.py"):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and node.module.startswith(package):
                    private = [a.name for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
                    if private:
                        offenders.append(f"{path.relative_to(ROOT)}: from {node.module} import {private}")
    assert not offenders, "\n".join(offenders)


# one home per rule (issue 36 item 4): "now" is read in db/clock.py only
CLOCK_HOME = "db/clock.py"


def clock_reads(path: Path) -> list[int]:
    """Lines of `path` that call `<something>.now(...)` or `utcnow(...)` on the datetime module."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return sorted(node.lineno for node in ast.walk(tree)
                  if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                  and node.func.attr in ("now", "utcnow") and "datetime" in ast.unparse(node.func.value))


def test_now_is_read_in_one_place() -> None:
    offenders = []
    for package in ("study", "db", "analysis", "surveys", "pecan", "aprel_baseline", "benchmarks", "scripts"):
        for path in sorted((ROOT / package).rglob("*.py")):
            lines = clock_reads(path)
            if lines and str(path.relative_to(ROOT)) != CLOCK_HOME:
                offenders.append(f"{path.relative_to(ROOT)}:{lines}")
    assert not offenders, "call db.clock.utcnow instead: " + ", ".join(offenders)


def test_the_clock_check_sees_a_second_clock(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("import datetime as dt\nfrom datetime import datetime\n"
                     "a = dt.datetime.now(dt.timezone.utc)\nb = datetime.utcnow()\nc = dt.date.today()\n")
    assert clock_reads(probe) == [3, 4]
    assert clock_reads(ROOT / CLOCK_HOME)  # the home itself is seen


# scripts sorted (issue 36 item 5): speed benchmarks and experiments run the code as a user would
BENCH_FOLDERS = ("benchmarks/speed", "benchmarks/experiments")
MOCK_MODULES = ("unittest.mock", "mock")
PROJECT = ("pecan", "study", "db", "analysis", "surveys", "aprel_baseline", "atomic_files")


def _imported_names(tree: ast.AST) -> dict[str, str]:
    """name bound by an import in `tree` -> the module or object it names (`import a.b` binds a)."""
    bound: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                bound[alias.asname or alias.name.split(".")[0]] = alias.name if alias.asname else alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.module:
            for alias in node.names:
                bound[alias.asname or alias.name] = f"{node.module}.{alias.name}"
    return bound


def _root(node: ast.AST) -> str | None:
    """The name an attribute chain starts from (`a` of `a.b.c`), None for anything else."""
    while isinstance(node, ast.Attribute):
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def patches(path: Path) -> list[str]:
    """How `path` patches code it imports, as 'line: what': a mock import, an assignment to (or
    deletion of) an attribute of an imported name (`training.fit = ...`, also inside a tuple, at any
    depth of the file), a `setattr`/`delattr` on one."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bound = _imported_names(tree)
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, f"import {a.name}") for a in node.names if a.name.startswith(MOCK_MODULES)]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [f"{node.module}.{a.name}" for a in node.names]
            found += [(node.lineno, f"from {node.module} import {n.rpartition('.')[2]}") for n in names
                      if node.module.startswith(MOCK_MODULES) or n.startswith(MOCK_MODULES)]
        targets: list[ast.AST] = []
        if isinstance(node, ast.Assign):
            targets = list(node.targets)
        elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
            targets = [node.target]
        elif isinstance(node, ast.Delete):
            targets = list(node.targets)
        while targets:
            target = targets.pop()
            if isinstance(target, (ast.Tuple, ast.List)):
                targets += target.elts
            elif isinstance(target, ast.Attribute) and _root(target) in bound:
                found.append((node.lineno, f"assigns {ast.unparse(target)}"))
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("setattr", "delattr")
                and node.args and _root(node.args[0]) in bound):
            found.append((node.lineno, f"{node.func.id}({ast.unparse(node.args[0])}, ...)"))
    return [f"{line}: {what}" for line, what in sorted(found)]


def private_uses(path: Path) -> list[str]:
    """The project's `_private` names `path` imports or reads off an imported project module, as
    'line: name'."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bound = {k: v for k, v in _imported_names(tree).items() if v.split(".")[0] in PROJECT}
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in PROJECT:
            found += [(node.lineno, f"{node.module}.{a.name}") for a in node.names
                      if a.name.startswith("_") and not a.name.startswith("__")]
        elif (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
              and _root(node) in bound):
            found.append((node.lineno, ast.unparse(node)))
    return [f"{line}: {name}" for line, name in sorted(found)]


def test_speed_benchmarks_and_experiments_patch_nothing() -> None:
    """Nor do the helpers they share (benchmarks/_*.py: _group_fits.py patched for the diagnostics)."""
    offenders = [f"{path.relative_to(ROOT)}:{hit}" for folder in ("benchmarks", *BENCH_FOLDERS)
                 for path in sorted((ROOT / folder).glob("*.py")) for hit in patches(path)]
    assert not offenders, "a diagnostic that patches internals is deleted, not kept:\n" + "\n".join(offenders)


def test_experiments_use_the_public_api() -> None:
    offenders = [f"{path.relative_to(ROOT)}:{hit}" for path in sorted((ROOT / "benchmarks/experiments").glob("*.py"))
                 for hit in private_uses(path)]
    assert not offenders, "\n".join(offenders)


def test_benchmarks_holds_no_loose_scripts() -> None:
    """Every script is in speed/ or experiments/; the top level keeps only `_helpers` both share."""
    loose = sorted(p.name for p in (ROOT / "benchmarks").glob("*.py") if not p.name.startswith("_"))
    assert not loose, loose
    assert sorted((ROOT / "benchmarks/speed").glob("bench_*.py")) and sorted((ROOT / "benchmarks/experiments").glob("*.py"))


def test_every_script_names_its_own_path() -> None:
    """The usage line of each script's docstring runs it from where it is."""
    stale = [str(p.relative_to(ROOT)) for folder in BENCH_FOLDERS for p in sorted((ROOT / folder).glob("*.py"))
             if str(p.relative_to(ROOT)) not in (ast.get_docstring(ast.parse(p.read_text(encoding="utf-8"))) or "")]
    assert not stale, stale


def test_the_script_checks_see_a_planted_patch(tmp_path: Path) -> None:
    """What the deleted diagnostics did is seen (diag_restart_merges, diag_group_challenger,
    _group_fits), and ordinary attribute writes are not."""
    probe = tmp_path / "diag_probe.py"
    probe.write_text("from unittest import mock\nimport pecan.training as training\n"
                     "from study.benchmark.runner import _style_measure, run_job\n"
                     "def main(spy, fit, args):\n"
                     "    training.train_restarts = spy\n"
                     "    training.train_restarts, training.TrajectoryCodec.fit = spy, staticmethod(fit)\n"
                     "    setattr(training, 'train_pecan', spy)\n"
                     "    with mock.patch.object(training.ClusterStandardizer, 'fit', fit):\n"
                     "        return training._restart_seed(args.seed), run_job\n")
    assert patches(probe) == ["1: from unittest import mock", "5: assigns training.train_restarts",
                              "6: assigns training.TrajectoryCodec.fit", "6: assigns training.train_restarts",
                              "7: setattr(training, ...)"]
    assert private_uses(probe) == ["3: study.benchmark.runner._style_measure", "9: training._restart_seed"]
    probe.write_text("import argparse\nimport numpy as np\nfrom study.benchmark.envs import get_env\n"
                     "args = argparse.Namespace()\nargs.seeds = [0]\nclass Row:\n    pass\nrow = Row()\n"
                     "row.value = np.zeros(2)\nenv = get_env('driving')\nmeasure = env.style_measure\n")
    assert patches(probe) == [] and private_uses(probe) == []


# tests mirror the packages (issue 36 item 6): tests/study/app/ holds the tests of study/app/
CROSS_CUTTING_TESTS = {"reliability": "failure modes across the app, the database and the CLI together"}


def misplaced_tests(root: Path) -> list[str]:
    """Python files under `root`/tests that break the mirror, as 'path: why': a file in
    tests/<pkg>/<sub>/ with no package <pkg>/<sub>/ (an __init__.py) in the source tree, a top
    folder that is neither a package nor listed in CROSS_CUTTING_TESTS, or a test named after a
    sub-package (tests/study/test_engine_x.py) left outside that sub-package's folder.
    Files directly in tests/ test the whole project."""
    found: list[str] = []
    for path in sorted((root / "tests").rglob("*.py")):
        rel = path.relative_to(root / "tests")
        if len(rel.parts) == 1 or rel.parts[0] in CROSS_CUTTING_TESTS:
            continue
        source = root.joinpath(*rel.parts[:-1])
        if not (source / "__init__.py").is_file():
            found.append(f"tests/{rel.as_posix()}: no package {source.relative_to(root).as_posix()}/")
            continue
        subpackages = {d.name for d in source.iterdir() if (d / "__init__.py").is_file()}
        named = next((s for s in sorted(subpackages) if path.name.startswith(f"test_{s}_")), None)
        if named:
            found.append(f"tests/{rel.as_posix()}: belongs in tests/{rel.parent.as_posix()}/{named}/")
    return found


def test_tests_mirror_the_package_layout() -> None:
    offenders = misplaced_tests(ROOT)
    assert not offenders, "move each test to the folder of the package it tests:\n" + "\n".join(offenders)


def test_the_mirror_check_sees_a_planted_misplaced_test(tmp_path: Path) -> None:
    """A test folder with no package behind it, an unlisted top folder and a sub-package's test
    left at the top are seen; the mirrored, top-level, cross-cutting and data files are not."""
    for package in ("study", "study/app", "study/engine"):
        (tmp_path / package).mkdir(parents=True)
        (tmp_path / package / "__init__.py").write_text("")
    for test in ("test_layout.py", "study/conftest.py", "study/test_plan.py", "study/app/test_app_pages.py",
                 "study/engine/test_engine_session.py", "reliability/test_reliability_tokens.py",
                 "study/simulated/test_pilot_run.py", "study/test_engine_decline.py", "scratch/test_x.py"):
        (tmp_path / "tests" / test).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "tests" / test).write_text("")
    (tmp_path / "tests/study/app/data").mkdir()
    (tmp_path / "tests/study/app/data/rows.json").write_text("{}")
    assert misplaced_tests(tmp_path) == [
        "tests/scratch/test_x.py: no package scratch/",
        "tests/study/simulated/test_pilot_run.py: no package study/simulated/",
        "tests/study/test_engine_decline.py: belongs in tests/study/engine/",
    ]


def test_cli_help_lists_commands() -> None:
    from typer.testing import CliRunner

    from study.cli import app

    result = CliRunner().invoke(app, ["--help"])
    assert result.exit_code == 0, result.output
    assert "data" in result.output
