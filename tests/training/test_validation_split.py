"""The committed validation split: whole takes, about a tenth, stratified, reproducible."""
from __future__ import annotations

import collections
import subprocess
import sys
from pathlib import Path

import pytest

from training.common import SPLIT_FILE, split_takes, validation_names
from training.data_access import dataset_root, list_takes
from training.make_split import make_split
from training.prepare import find_takes

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def root():
    return dataset_root()


@pytest.fixture(scope="module")
def takes(root):
    return list_takes(root)


@pytest.fixture(scope="module")
def val():
    return validation_names()


def test_data_access_cli_prints_the_root(root):
    out = subprocess.run([sys.executable, "-m", "training.data_access"], cwd=REPO,
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(root)
    assert {"dataset-1", "dataset-2"} <= {p.name for p in root.iterdir()}


def test_the_whole_training_set_is_listed(takes):
    by_part = collections.Counter(t.part for t in takes)
    assert by_part == {"dataset-1": 152, "dataset-2": 2640}  # the counts documented with the archive
    assert len({t.name for t in takes}) == len(takes)


def test_split_file_holds_whole_take_names_once():
    lines = [ln.strip() for ln in SPLIT_FILE.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert len(lines) == len(set(lines))
    assert all("." not in ln and "/" not in ln and " " not in ln for ln in lines)


def test_every_validation_take_exists(takes, val):
    assert val - {t.name for t in takes} == set()


def test_split_is_reproducible(root, val):
    assert set(make_split(find_takes(root))) == val


def test_train_and_validation_are_disjoint_and_complete(root, val):
    takes = find_takes(root)
    train, valid = split_takes(takes)
    train_names, valid_names = {t["name"] for t in train}, {t["name"] for t in valid}
    assert train_names.isdisjoint(valid_names)
    assert train_names | valid_names == {t["name"] for t in takes}
    assert valid_names == val


def test_about_a_tenth_overall_and_per_part(takes, val):
    assert 0.09 <= len(val) / len(takes) <= 0.11
    for part in ("dataset-1", "dataset-2"):
        names = [t.name for t in takes if t.part == part]
        share = len(val.intersection(names)) / len(names)
        assert 0.07 <= share <= 0.13, (part, share)


def test_stratified_by_part_content_and_style(takes, val):
    """Each (part, content, style) group of 5+ takes gives round(n/10) takes (at least one); the
    smaller groups of a content are pooled and give round(n/10) of the pool. So each content of 10+
    takes is represented and off a tenth by at most half a take per group plus half for the pool."""
    groups, contents = collections.defaultdict(list), collections.defaultdict(list)
    for t in takes:
        groups[t.part, t.content, t.style].append(t.name in val)
        contents[t.part, t.content].append(t.name in val)
    big = collections.Counter()
    for key, flags in groups.items():
        if len(flags) >= 5:
            big[key[:2]] += 1
            assert abs(sum(flags) - 0.1 * len(flags)) <= 0.5 or sum(flags) == 1, (key, len(flags), sum(flags))
    for key, flags in contents.items():
        if len(flags) >= 10:
            assert sum(flags) >= 1, key
            assert abs(sum(flags) - 0.1 * len(flags)) <= 0.5 * big[key] + 0.5, (key, len(flags), sum(flags))
