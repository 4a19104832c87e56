"""Shared test helpers of the study suite: the fakes module, importable as `study_fakes`, and the
browser tests' helpers (tests/study/browser_helpers.py), importable as `study_browser_helpers`.

The tests are not a package (pytest runs with --import-mode=importlib), so both are loaded by path
here, before any test module of this folder is imported.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

FAKES_PATH = Path(__file__).with_name("fakes.py")
BROWSER_HELPERS_PATH = Path(__file__).with_name("browser_helpers.py")


def _load_fakes():
    if "study_fakes" in sys.modules:  # loaded by another conftest (tests/reliability): register it too
        from study.app import workers

        workers.register_path_module(sys.modules["study_fakes"])
        return sys.modules["study_fakes"]
    spec = importlib.util.spec_from_file_location("study_fakes", FAKES_PATH)
    module = importlib.util.module_from_spec(spec)
    sys.modules["study_fakes"] = module
    spec.loader.exec_module(module)
    from study.app import workers

    workers.register_path_module(module)  # the fakes' functions may run in the app's worker processes
    return module


def _load_browser_helpers():
    if "study_browser_helpers" not in sys.modules:
        spec = importlib.util.spec_from_file_location("study_browser_helpers", BROWSER_HELPERS_PATH)
        module = importlib.util.module_from_spec(spec)
        sys.modules["study_browser_helpers"] = module
        spec.loader.exec_module(module)
    return sys.modules["study_browser_helpers"]


_load_fakes()
_load_browser_helpers()
