"""Fixtures for the aprel_baseline tests: the loop reference module (loaded by path, importlib mode)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest


def load_loop_reference() -> ModuleType:
    """Import tests/aprel_baseline/loop_reference.py by path (tests are not a package)."""
    path = Path(__file__).with_name("loop_reference.py")
    spec = importlib.util.spec_from_file_location("aprel_loop_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def loop_ref() -> ModuleType:
    return load_loop_reference()
