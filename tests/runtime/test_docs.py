"""The repository explains itself: no citation of a document outside it, and every section a comment
cites in the project's own docs/ exists there (a heading of that file)."""
from __future__ import annotations

import os
import pathlib
import re
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
SUFFIXES = (".py", ".md", ".toml")
SKIP_DIRS = {".git", ".cache", "build", "dist", "runs", "__pycache__", ".pytest_cache"}
SECTION = "\u00a7"
# Built from parts so that this file does not match itself.
OUTSIDE = ("spec " + SECTION, "DESIGN " + SECTION, "DESIGN" + ".md", "blender" + "-notes", "phasebetweener" + "-spec",
           "shared" + "/docs")
SPEC_SECTION = re.compile(r"\bspec " + SECTION + r"?\s?(?:\d|[A-Z]\.\d)")
"""A section of that outside document cited by number, with or without the section sign."""
CITATION = re.compile(r"(docs/[\w-]+\.md)((?:[ ,]*(?:and )?" + SECTION + r"[^" + SECTION + r",;()`\n]+)+)")


def repository_files() -> list[pathlib.Path]:
    """Tracked and untracked-but-not-ignored .py/.md/.toml files; a directory walk where git is unavailable."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                             capture_output=True, check=True, timeout=60).stdout.decode()
        paths = [REPO / p for p in out.split("\0") if p]
    except (OSError, subprocess.SubprocessError):
        paths = []
        for root, dirs, files in os.walk(REPO):
            dirs[:] = [d for d in dirs if d not in SKIP_DIRS and not d.startswith(".venv")]
            paths += [pathlib.Path(root) / f for f in files]
    return sorted(p for p in paths if p.suffix in SUFFIXES and p.is_file())


def headings(doc: pathlib.Path) -> list[str]:
    return [m[1].strip() for m in re.finditer(r"(?m)^#{1,6}\s+(.+)$", doc.read_text(encoding="utf-8"))]


def test_the_walk_finds_the_code_and_the_docs():
    names = {p.relative_to(REPO).as_posix() for p in repository_files()}
    assert {"README.md", "blender_manifest.toml", "model_runtime/features.py", "docs/features.md"} <= names
    assert not any(n.startswith((".venv", ".cache/")) for n in names)


def test_no_reference_to_documents_outside_the_repository():
    found = []
    for path in repository_files():
        for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            found += [f"{path.relative_to(REPO)}:{n}: {needle!r} in {line.strip()[:100]}"
                      for needle in OUTSIDE if needle in line]
            found += [f"{path.relative_to(REPO)}:{n}: {m[0]!r} in {line.strip()[:100]}"
                      for m in SPEC_SECTION.finditer(line)]
    assert not found, ("these lines cite documents that are not in the repository; cite docs/ or the paper "
                       "instead:\n" + "\n".join(found))


def test_every_cited_section_exists():
    cited, missing = 0, []
    for path in repository_files():
        for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            for m in CITATION.finditer(line):
                doc = REPO / m[1]
                names = headings(doc) if doc.is_file() else []
                for part in m[2].split(SECTION)[1:]:
                    text = part.strip(" ,.:").removesuffix(" and").strip()
                    cited += 1
                    ok = any(text == h or (text.startswith(h) and not text[len(h)].isalnum()) for h in names)
                    if not ok:
                        missing.append(f"{path.relative_to(REPO)}:{n}: {m[1]} has no section {text!r}")
    assert not missing, "\n".join(missing)
    assert cited > 0


@pytest.mark.parametrize("doc", ["architecture", "features", "network", "blender-api"])
def test_design_documents_are_linked_from_the_readme(doc):
    assert (REPO / "docs" / f"{doc}.md").is_file()
    assert f"(docs/{doc}.md)" in (REPO / "README.md").read_text(encoding="utf-8")
