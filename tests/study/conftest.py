"""Shared test helpers of the study suite: the fakes module, importable as `study_fakes`.

The tests are not a package (pytest runs with --import-mode=importlib), so tests/study/fakes.py is
loaded by path here, before any test module of this folder is imported.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

FAKES_PATH = Path(__file__).with_name("fakes.py")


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


_load_fakes()
