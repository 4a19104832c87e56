"""The deployment's doors (issue 33, item 6), each with real processes or files."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable


# ------------------------------------------------------------ scripts/sysdeps.sh and the apt lock
FAKE_APT = """#!/usr/bin/env bash
# fails like apt-get does while another apt holds the lists' lock, $LOCKED times, then succeeds
echo "$*" >> "$CALLS"
n=$(wc -l < "$CALLS")
if [ "$n" -le "$LOCKED" ]; then
  echo "E: Could not get lock /var/lib/apt/lists/lock. It is held by process 4242 (unattended-upgr)" >&2
  exit 100
fi
"""


def _apt_get(tmp_path: Path, locked: int, wait_s: int) -> tuple[subprocess.CompletedProcess, list[str]]:
    """`apt_get update -qq` from scripts/sysdeps.sh against a fake apt-get locked `locked` times."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    (bin_dir / "apt-get").write_text(FAKE_APT)
    (bin_dir / "apt-get").chmod(0o755)
    calls = tmp_path / "calls"
    calls.unlink(missing_ok=True)
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}", CALLS=str(calls), LOCKED=str(locked),
               APT_RETRY_S="0", APT_LOCK_WAIT_S=str(wait_s))
    done = subprocess.run(["bash", "-c", f"source {ROOT / 'scripts' / 'sysdeps.sh'}; apt_get update -qq"],
                          env=env, capture_output=True, text=True, timeout=60)
    return done, calls.read_text().splitlines() if calls.exists() else []


def test_sysdeps_waits_for_another_apt_to_release_its_lock(tmp_path: Path) -> None:
    done, calls = _apt_get(tmp_path, locked=2, wait_s=600)
    assert done.returncode == 0, done.stderr
    assert len(calls) == 3 and done.stderr.count("another apt holds its lock") == 2
    # the install waits for dpkg's own lock too
    assert all("-o DPkg::Lock::Timeout=600" in c for c in calls)


def test_sysdeps_gives_up_with_apts_message_after_the_wait(tmp_path: Path) -> None:
    done, calls = _apt_get(tmp_path, locked=1000, wait_s=0)
    assert done.returncode == 100 and len(calls) == 1
    assert "Could not get lock" in done.stderr
