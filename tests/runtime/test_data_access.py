"""training.data_access on small real archives built from the BVH fixtures.

Every test unpacks into its own tmp cache folder; the repository's .cache/ is not touched.
"""
from __future__ import annotations

import io
import json
import os
import tarfile
from pathlib import Path

import pytest

from training import data_access
from training.data_access import Take, archive_path, dataset_root, list_takes

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
CONTENTS = {"dataset-1": ["dataset-1_walk", "dataset-1_run"],
            "dataset-2": ["dataset-2_walk", "dataset-2_wave-right-hand"]}
STYLES = {"dataset-1": ["dataset-1_normal", "dataset-1_sad"], "dataset-2": ["dataset-2_active", "dataset-2_normal"]}
TAKES = {  # name -> (fixture, content index, style index)
    "dataset-1_run_sad_001": ("run.bvh", 1, 1),
    "dataset-2_walk_normal_008": ("walk.bvh", 0, 1),
    "dataset-2_wave-right-hand_normal_005": ("wave.bvh", 1, 1),
}


def _add(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size = len(data)
    tar.addfile(info, io.BytesIO(data))


def make_archive(path: Path, takes=TAKES, top: str = ".", extra: dict[str, bytes] | None = None) -> Path:
    """A .tar.xz laid out like the training archive: <top>/dataset-N/{cfg/*.txt, take.bvh, take.json}."""
    with tarfile.open(path, "w:xz") as tar:
        for part in CONTENTS:
            _add(tar, f"{top}/{part}/cfg/content_label.txt", "\n".join(CONTENTS[part]).encode())
            _add(tar, f"{top}/{part}/cfg/style_label.txt", "\n".join(STYLES[part]).encode())
        for name, (fixture, c, s) in takes.items():
            part = name.split("_")[0]
            _add(tar, f"{top}/{part}/{name}.bvh", (FIXTURES / fixture).read_bytes())
            _add(tar, f"{top}/{part}/{name}.json", json.dumps({"content": c, "style": s}).encode())
        for name, data in (extra or {}).items():
            _add(tar, f"{top}/{name}", data)
    return path


@pytest.fixture
def archive(tmp_path):
    return make_archive(tmp_path / "mini-train.tar.xz")


def test_unpacks_and_lists_takes(archive, tmp_path):
    root = dataset_root(archive, tmp_path / "cache")
    assert root == tmp_path / "cache" / "mini-train"
    assert (root / "dataset-1").is_dir() and (root / "dataset-2").is_dir()
    takes = list_takes(root)
    assert takes == [
        Take("dataset-1_run_sad_001", root / "dataset-1" / "dataset-1_run_sad_001.bvh", "run", "sad", "dataset-1"),
        Take("dataset-2_walk_normal_008", root / "dataset-2" / "dataset-2_walk_normal_008.bvh",
             "walk", "normal", "dataset-2"),
        Take("dataset-2_wave-right-hand_normal_005", root / "dataset-2" / "dataset-2_wave-right-hand_normal_005.bvh",
             "wave-right-hand", "normal", "dataset-2"),
    ]
    assert takes[1].path.read_bytes() == (FIXTURES / "walk.bvh").read_bytes()


def test_second_call_does_not_unpack_again(archive, tmp_path):
    root = dataset_root(archive, tmp_path / "cache")
    marker = root / "marker"
    marker.write_text("still here")
    assert dataset_root(archive, tmp_path / "cache") == root
    assert marker.exists()


def test_same_bytes_with_new_mtime_is_not_unpacked_again(archive, tmp_path):
    root = dataset_root(archive, tmp_path / "cache")
    (root / "marker").write_text("still here")
    st = archive.stat()
    os.utime(archive, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert dataset_root(archive, tmp_path / "cache") == root
    assert (root / "marker").exists()


def test_changed_archive_is_unpacked_again(archive, tmp_path):
    root = dataset_root(archive, tmp_path / "cache")
    (root / "marker").write_text("stale")
    fewer = {k: v for k, v in TAKES.items() if k.startswith("dataset-2")}
    make_archive(archive, fewer)
    assert dataset_root(archive, tmp_path / "cache") == root
    assert not (root / "marker").exists()
    assert [t.name for t in list_takes(root)] == sorted(fewer)
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == ["mini-train"]  # no temp or old folders


def test_broken_archive_keeps_the_previous_data(archive, tmp_path):
    cache = tmp_path / "cache"
    root = dataset_root(archive, cache)
    before = sorted(p.name for p in root.rglob("*"))
    data = archive.read_bytes()
    archive.write_bytes(data[: len(data) // 2])  # truncated download
    with pytest.raises((tarfile.TarError, EOFError, OSError)):
        dataset_root(archive, cache)
    assert sorted(p.name for p in root.rglob("*")) == before
    assert sorted(p.name for p in cache.iterdir()) == ["mini-train"]


def test_archive_with_a_top_folder(tmp_path):
    archive = make_archive(tmp_path / "wrapped.tar.xz", top="bandai")
    root = dataset_root(archive, tmp_path / "cache")
    assert root == tmp_path / "cache" / "wrapped"
    assert len(list_takes(root)) == len(TAKES)


def test_archive_without_dataset_parts_is_refused(tmp_path):
    archive = tmp_path / "other.tar.xz"
    with tarfile.open(archive, "w:xz") as tar:
        _add(tar, "./notes/readme.txt", b"no motion here")
    with pytest.raises(ValueError, match="dataset-1/"):
        dataset_root(archive, tmp_path / "cache")
    assert list((tmp_path / "cache").iterdir()) == []


def test_missing_archive_says_how_to_fix(tmp_path):
    with pytest.raises(FileNotFoundError, match=data_access.ARCHIVE_ENV):
        dataset_root(tmp_path / "nope.tar.xz", tmp_path / "cache")


def test_environment_variable_names_the_archive(monkeypatch, tmp_path):
    monkeypatch.setenv(data_access.ARCHIVE_ENV, str(tmp_path / "elsewhere.tar.xz"))
    assert archive_path() == (tmp_path / "elsewhere.tar.xz").resolve()
    monkeypatch.delenv(data_access.ARCHIVE_ENV)
    assert archive_path() == data_access.DEFAULT_ARCHIVE.resolve()


def test_label_outside_cfg_is_an_error(tmp_path):
    bad = {"dataset-2_walk_normal_008": ("walk.bvh", 0, 7)}
    root = dataset_root(make_archive(tmp_path / "bad.tar.xz", bad), tmp_path / "cache")
    with pytest.raises(ValueError, match="outside cfg"):
        list_takes(root)


def test_label_without_bvh_is_an_error(archive, tmp_path):
    root = dataset_root(archive, tmp_path / "cache")
    (root / "dataset-2" / "dataset-2_walk_normal_008.bvh").unlink()
    with pytest.raises(FileNotFoundError, match="dataset-2_walk_normal_008.bvh"):
        list_takes(root)
