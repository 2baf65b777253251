"""Set up PhaseBetween's development environments, then run the demo or the tests.

    python3.11 tools/dev_env.py                 # set up only
    python3.11 tools/dev_env.py demo [ARGS]     # set up .venv/, then run tools/demo.py with it
    python3.11 tools/dev_env.py test [ARGS]     # set up both venvs, then run tools/run_tests.py [ARGS]

Two virtual environments at the repository root, each described by one pinned
requirement file:

    .venv/       requirements/dev.txt          runtime, training and Blender 5.0 tiers, demo
    .venv-4.5/   requirements/blender-4.5.txt  Blender 4.5 LTS compatibility tier

A venv that is missing (or made by another Python than 3.11) is (re)created.
Each venv holds a stamp file with a hash of its requirement file(s) and its
interpreter version; while the stamp matches, nothing is installed, so a
second run takes well under a second. Otherwise ``pip install -r`` brings the
venv to the pins (an existing venv is accepted: pip only adds what is missing
or differs), ``pip check`` verifies it, and the stamp is written. Every run also
checks that the venv's site-packages holds ``phasebetween-repo.pth``, the
repository root as a relative path, so the repository's packages and ``tools``
import from any script without sys.path edits (see pyproject.toml).

Standard library only: this runs before any venv exists.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PYTHON = (3, 11)
"""bpy wheels are cp311 only (Requires-Python ==3.11.*)."""
STAMP_NAME = ".phasebetween-setup-stamp"
STAMP_FORMAT = "1"
"""Bump to force every venv to be re-verified after a change to this script's install steps."""
PTH_NAME = "phasebetween-repo.pth"


@dataclasses.dataclass(frozen=True)
class Env:
    """One virtual environment and the requirement file that pins it (paths relative to the repo)."""

    venv: str
    requirements: str

    @property
    def path(self) -> Path:
        return REPO / self.venv

    @property
    def site_packages(self) -> Path:
        if os.name == "nt":
            return self.path / "Lib" / "site-packages"
        return self.path / "lib" / f"python{PYTHON[0]}.{PYTHON[1]}" / "site-packages"

    @property
    def python(self) -> Path:
        if os.name == "nt":
            return self.path / "Scripts" / "python.exe"
        return self.path / "bin" / "python"


DEV = Env(".venv", "requirements/dev.txt")
BLENDER_45 = Env(".venv-4.5", "requirements/blender-4.5.txt")
ENVS = (DEV, BLENDER_45)


def log(msg: str) -> None:
    print(f"setup: {msg}", flush=True)


def requirement_files(path: Path) -> list[Path]:
    """The requirement file and every file it includes with -r / -c (recursively)."""
    seen: list[Path] = []
    todo = [path]
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.append(p)
        for line in p.read_text(encoding="utf-8").splitlines():
            parts = line.split("#", 1)[0].split()
            if len(parts) == 2 and parts[0] in ("-r", "-c", "--requirement", "--constraint"):
                todo.append((p.parent / parts[1]).resolve())
    return seen


def venv_python_version(env: Env) -> str | None:
    """``sys.version`` of the venv's interpreter, or None if it is missing or does not run."""
    if not env.python.exists():
        return None
    try:
        out = subprocess.run(
            [str(env.python), "-c", "import sys; print(sys.version_info[0], sys.version_info[1], sys.version)"],
            capture_output=True, text=True, timeout=60, check=True,
        ).stdout.split(maxsplit=2)
    except (OSError, subprocess.SubprocessError):
        return None
    if (int(out[0]), int(out[1])) != PYTHON:
        return None
    return out[2].strip()


def stamp_for(env: Env, python_version: str) -> str:
    h = hashlib.sha256()
    h.update(f"format {STAMP_FORMAT}\npython {python_version}\n".encode())
    for f in requirement_files(REPO / env.requirements):
        h.update(f"{f.relative_to(REPO).as_posix()}\n".encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def run(cmd: list[str]) -> None:
    log("$ " + " ".join(cmd))
    rc = subprocess.call(cmd, cwd=REPO)
    if rc != 0:
        raise SystemExit(f"setup: failed (exit {rc}): {' '.join(cmd)}\n"
                         "setup: fix the error above and run the same command again.")


def ensure_repo_path(env: Env) -> None:
    """Put the repository root on the venv's import path: PTH_NAME in its site-packages holds the root as a
    path relative to that folder, so the packages and ``tools`` import without sys.path edits, and a venv
    reached through a link from another checkout resolves to that checkout."""
    sp = env.site_packages
    want = os.path.relpath(REPO, sp) + "\n"
    pth = sp / PTH_NAME
    if sp.is_dir() and (not pth.is_file() or pth.read_text() != want):
        pth.write_text(want)
        log(f"{env.venv}: the repository root is on its import path ({PTH_NAME})")


def ensure(env: Env, force: bool = False) -> None:
    """Make ``env`` match its requirement file; cheap when its stamp is current."""
    t0 = time.monotonic()
    version = venv_python_version(env)
    if version is None:
        why = "does not exist" if not env.path.exists() else "is broken or not Python 3.11"
        log(f"{env.venv} {why}: creating it with {sys.executable}")
        run([sys.executable, "-m", "venv", "--clear", str(env.path)])
        version = venv_python_version(env)
        if version is None:
            raise SystemExit(f"setup: {env.venv} was created but its python does not run")
    ensure_repo_path(env)
    stamp_file = env.path / STAMP_NAME
    want = stamp_for(env, version)
    if not force and stamp_file.exists() and stamp_file.read_text().strip() == want:
        log(f"{env.venv} up to date with {env.requirements} ({time.monotonic() - t0:.2f} s)")
        return
    log(f"{env.venv}: installing {env.requirements}")
    py = str(env.python)
    run([py, "-m", "pip", "install", "--disable-pip-version-check", "-r", str(REPO / env.requirements)])
    run([py, "-m", "pip", "check", "--disable-pip-version-check"])
    tmp = stamp_file.with_suffix(".tmp")
    tmp.write_text(want + "\n")
    os.replace(tmp, stamp_file)
    log(f"{env.venv} ready ({time.monotonic() - t0:.1f} s)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python3.11 tools/dev_env.py",
        description="Set up the venvs, then optionally run the demo or the test suite.",
    )
    p.add_argument("command", nargs="?", choices=("demo", "test"),
                   help="demo: run tools/demo.py; test: run every test tier (tools/run_tests.py)")
    p.add_argument("--force", action="store_true", help="reinstall and re-verify even if the stamps match")
    p.add_argument("args", nargs=argparse.REMAINDER, help="passed on to tools/demo.py or tools/run_tests.py")
    a = p.parse_args(argv)

    if sys.version_info[:2] != PYTHON:
        print(f"setup: PhaseBetween needs Python {PYTHON[0]}.{PYTHON[1]} (Blender's bpy wheels are cp311), "
              f"this is {sys.version.split()[0]}.\nsetup: run it as: python3.11 tools/dev_env.py "
              + " ".join(sys.argv[1:]), file=sys.stderr)
        return 2

    for env in (DEV,) if a.command == "demo" else ENVS:
        ensure(env, force=a.force)

    if a.command == "demo":
        demo = REPO / "tools" / "demo.py"
        if not demo.exists():
            print("setup: the environments are ready, but tools/demo.py does not exist yet "
                  "(it comes with the add-on); nothing to demo.", file=sys.stderr)
            return 1
        return subprocess.call([str(DEV.python), str(demo), *a.args], cwd=REPO)
    if a.command == "test":
        return subprocess.call([str(DEV.python), str(REPO / "tools" / "run_tests.py"), *a.args], cwd=REPO)
    return 0


if __name__ == "__main__":
    sys.exit(main())
