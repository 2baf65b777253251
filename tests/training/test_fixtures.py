"""tests/fixtures/*.bvh are exact excerpts of training takes, remade by tools/cut_fixture.py."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from training.common import validation_names
from training.data_access import dataset_root, list_takes

REPO = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("cut_fixture", REPO / "tools" / "cut_fixture.py")
cut_fixture = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cut_fixture)


def split_bvh(data: bytes) -> tuple[list[bytes], list[bytes]]:
    """(header lines up to MOTION, frame lines) of a BVH file."""
    lines = data.splitlines()
    i = lines.index(b"MOTION")
    return lines[: i + 1], [ln for ln in lines[i + 3:] if ln.strip()]


@pytest.fixture(scope="module")
def takes():
    return {t.name: t for t in list_takes(dataset_root())}


@pytest.mark.parametrize("fixture,take,start,count", cut_fixture.FIXTURES)
def test_fixture_is_an_exact_excerpt(takes, fixture, take, start, count):
    ours = (REPO / "tests" / "fixtures" / fixture).read_bytes()
    source = takes[take].path.read_bytes()
    assert ours == cut_fixture.cut(source, start, count)  # reproducible with tools/cut_fixture.py
    head, frames = split_bvh(ours)
    src_head, src_frames = split_bvh(source)
    assert head == src_head
    assert frames == src_frames[start:start + count]
    assert ours.splitlines()[len(head)] == b"Frames:\t%d" % count
    assert len(ours) < 300_000


def test_fixtures_come_from_validation_takes():
    assert {take for _, take, _, _ in cut_fixture.FIXTURES} <= validation_names()


def test_fixtures_are_credited():
    readme = (REPO / "tests" / "fixtures" / "README.md").read_text()
    assert "Bandai Namco Research Inc." in readme and "CC BY-NC 4.0" in readme
    for fixture, take, start, count in cut_fixture.FIXTURES:
        assert f"`{fixture}`" in readme and take in readme and f"{start}–{start + count - 1}" in readme


def test_cut_refuses_frames_outside_the_take():
    data = (REPO / "tests" / "fixtures" / "run.bvh").read_bytes()
    with pytest.raises(ValueError, match="outside"):
        cut_fixture.cut(data, 100, 10)
    with pytest.raises(ValueError, match="MOTION"):
        cut_fixture.cut(b"HIERARCHY\nROOT x\n", 0, 1)
