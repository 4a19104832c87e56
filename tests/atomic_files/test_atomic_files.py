"""The one atomic file write (`atomic_files`): the new file or the old one, never half of one, and
no temporary left either way."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

import atomic_files as af


def test_writes_the_file_creating_its_folder_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = af.write_text_atomic(tmp_path / "a" / "b" / "side.json", "{}\n")
    assert path == tmp_path / "a" / "b" / "side.json" and path.read_text() == "{}\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["side.json"]


def test_replaces_an_old_file_whole(tmp_path: Path) -> None:
    path = tmp_path / "m.pt"
    path.write_bytes(b"old")
    af.write_atomic(path, lambda tmp: tmp.write_bytes(b"new"), fsync=False)
    assert path.read_bytes() == b"new" and sorted(p.name for p in tmp_path.iterdir()) == ["m.pt"]


@pytest.mark.parametrize("fsync", [True, False])
def test_a_failed_write_keeps_the_old_file_and_removes_the_temporary(tmp_path: Path, fsync: bool) -> None:
    path = tmp_path / "d.npz"
    path.write_bytes(b"old")

    def broken(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        af.write_atomic(path, broken, fsync=fsync)
    assert path.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]


def test_the_temporary_lies_beside_keeps_the_suffix_and_is_per_process_and_thread(tmp_path: Path) -> None:
    tmp = af.temporary_beside(tmp_path / "driving.pt")
    assert tmp.parent == tmp_path and tmp.suffix == ".pt" and tmp.name.startswith(".driving.")
    assert f".{os.getpid()}.{threading.get_ident()}.tmp" in tmp.name
    seen: list[Path] = []
    other = threading.Thread(target=lambda: seen.append(af.temporary_beside(tmp_path / "driving.pt")))
    other.start()
    other.join()
    assert seen[0] != tmp


def test_the_write_sees_the_temporary_not_the_final_name(tmp_path: Path) -> None:
    path = tmp_path / "x.txt"
    during: list[bool] = []
    af.write_atomic(path, lambda tmp: (tmp.write_text("x"), during.append(path.exists())))
    assert during == [False] and path.read_text() == "x"
