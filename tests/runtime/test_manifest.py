"""blender_manifest.toml is complete, and its permissions say what the shipped code really does."""
from __future__ import annotations

import re
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
MANIFEST = tomllib.loads((REPO / "blender_manifest.toml").read_text())
SHIPPED = ("phasebetween_addon", "model_runtime")
# what would need a "network" or "clipboard" permission (extensions.blender.org's permission keys)
NETWORK = re.compile(r"^\s*(import|from)\s+(socket|ssl|urllib|http|requests|ftplib|smtplib|xmlrpc|asyncio)\b", re.M)
CLIPBOARD = re.compile(r"\.clipboard\b")


def shipped_sources():
    for package in SHIPPED:
        yield from sorted((REPO / package).rglob("*.py"))


def test_the_identity_and_contact_fields_are_there():
    for key in ("id", "version", "name", "tagline", "maintainer", "website", "type", "tags", "blender_version_min",
                "license", "copyright", "platforms", "permissions"):
        assert MANIFEST.get(key), key
    assert re.fullmatch(r"[^<>]+ <[^@<>\s]+@[^@<>\s]+>", MANIFEST["maintainer"])   # a name and an e-mail address
    assert re.fullmatch(r"https://\S+", MANIFEST["website"])
    assert MANIFEST["license"] == ["SPDX:GPL-3.0-or-later"]


def test_copyright_names_the_authors_and_the_training_data():
    for entry in MANIFEST["copyright"]:      # Blender's rule: a year (or two joined by "-"), then a name
        assert re.fullmatch(r"\d{4}(-\d{4})? \S.*", entry), entry
    assert any("PhaseBetween developers" in e for e in MANIFEST["copyright"])
    assert any("Bandai Namco Research Inc." in e for e in MANIFEST["copyright"])


def test_the_permissions_are_what_the_shipped_code_does():
    permissions = MANIFEST["permissions"]
    assert set(permissions) == {"files"}
    text = permissions["files"]
    assert len(text) <= 64 and text[-1].isalnum()            # Blender's terse-description rule
    assert "ONNX" in text and ".blend" in text
    for path in shipped_sources():
        source = path.read_text()
        rel = path.relative_to(REPO)
        assert not NETWORK.search(source), f"{rel} uses the network: the manifest declares no 'network' permission"
        assert not CLIPBOARD.search(source), f"{rel} uses the clipboard: the manifest declares no 'clipboard' one"
    bake = (REPO / "phasebetween_addon" / "bake_cli.py").read_text()
    assert "open_mainfile" in bake and "save_as_mainfile" in bake   # the .blend files the text names


def test_the_readme_keeps_the_zip_off_the_public_platform():
    readme = " ".join((REPO / "README.md").read_text().split())
    assert "extensions.blender.org" in readme
    assert re.search(r"non-commercial licence keeps the zip off the public Blender Extensions Platform", readme)
