"""Run PhaseBetween's lint step and test tiers, in order, each with its own interpreter, and report each.

    .venv/bin/python tools/run_tests.py                    # the lint step, then every tier
    .venv/bin/python tools/run_tests.py runtime blender    # some tiers
    .venv/bin/python tools/run_tests.py lint               # only the lint step
    .venv/bin/python tools/run_tests.py training -- -k split -x   # pytest arguments after --
    .venv/bin/python tools/run_tests.py --list

Steps (see README.md):

    lint          ruff check .    .venv      ruff with pyproject.toml's rules; any finding fails the run
    runtime       tests/runtime   .venv      bpy and torch blocked by a meta-path finder
    training      tests/training  .venv      torch
    blender       tests/blender   .venv      bpy 5.0
    blender-4.5   tests/blender   .venv-4.5  bpy 4.5 LTS, the same tests

A tier fails when pytest fails, collects no test, skips a test that is not
marked ``allow_skip`` (tests/conftest.py), or runs past its timeout (the
process group is killed: bpy 4.5 can hang at exit). Every tier runs even when
an earlier one failed; the exit status is non-zero when any failed. The last
line reads ``total: N passed, N failed, N skipped``, where a tier that failed
without a failing test (timeout, crash, forbidden skip, no test) counts as one failure.

Standard library only. Run ``python3.11 tools/dev_env.py`` first to make the venvs.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class Tier:
    name: str
    venv: str
    tests: str
    env: dict[str, str]

    @property
    def python(self) -> Path:
        if os.name == "nt":
            return REPO / self.venv / "Scripts" / "python.exe"
        return REPO / self.venv / "bin" / "python"


LINT = Tier("lint", ".venv", ".", {})
"""Not a pytest tier: ``ruff check`` over the repository (its configuration is in pyproject.toml)."""
TIERS = (
    LINT,
    Tier("runtime", ".venv", "tests/runtime", {"PHASEBETWEEN_BLOCK_IMPORTS": "bpy,torch"}),
    Tier("training", ".venv", "tests/training", {}),
    Tier("blender", ".venv", "tests/blender", {"PHASEBETWEEN_EXPECT_BLENDER": "5.0"}),
    Tier("blender-4.5", ".venv-4.5", "tests/blender", {"PHASEBETWEEN_EXPECT_BLENDER": "4.5"}),
)


@dataclasses.dataclass
class Result:
    tier: Tier
    ok: bool
    why: str
    passed: int = 0
    failed: int = 0
    skipped: int = 0
    seconds: float = 0.0


def counts(junit: Path) -> tuple[int, int, int] | None:
    """(passed, failed incl. errors, skipped) from a pytest JUnit XML file, or None if unreadable."""
    try:
        root = ET.parse(junit).getroot()
    except (OSError, ET.ParseError):
        return None
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    tests = sum(int(s.get("tests", 0)) for s in suites)
    failed = sum(int(s.get("failures", 0)) + int(s.get("errors", 0)) for s in suites)
    skipped = sum(int(s.get("skipped", 0)) for s in suites)
    return tests - failed - skipped, failed, skipped


def run_lint(tier: Tier, timeout: float) -> Result:
    """``ruff check`` over the repository: ok only when it reports nothing."""
    t0 = time.monotonic()
    try:
        rc = subprocess.call([str(tier.python), "-m", "ruff", "check", "--no-cache", tier.tests], cwd=REPO,
                             timeout=timeout)
    except subprocess.TimeoutExpired:
        return Result(tier, False, f"timed out after {timeout:.0f} s", seconds=time.monotonic() - t0)
    why = {0: "ok", 1: "ruff found problems (see above; `ruff check --fix` fixes some)"}.get(rc, f"ruff exited {rc}")
    return Result(tier, rc == 0, why, seconds=time.monotonic() - t0)


def run_tier(tier: Tier, pytest_args: list[str], timeout: float) -> Result:
    print(f"\n===== tier {tier.name}: {tier.tests} with {tier.venv} =====", flush=True)
    if not tier.python.exists():
        return Result(tier, False, f"{tier.venv} is missing: run python3.11 tools/dev_env.py")
    if tier is LINT:
        return run_lint(tier, timeout)
    with tempfile.TemporaryDirectory(prefix=f"phasebetween-{tier.name}-") as tmp:
        junit = Path(tmp) / "junit.xml"
        env = dict(os.environ, PHASEBETWEEN_TIER=tier.name, **tier.env)
        if "BLENDER_USER_RESOURCES" not in env:  # keep Blender off the user's own config and extensions
            (Path(tmp) / "blender-user").mkdir()
            env["BLENDER_USER_RESOURCES"] = str(Path(tmp) / "blender-user")
        cmd = [str(tier.python), "-m", "pytest", tier.tests, f"--junitxml={junit}", *pytest_args]
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, start_new_session=(os.name != "nt"))
        try:
            rc = proc.wait(timeout=timeout)
            why = ""
        except subprocess.TimeoutExpired:
            if os.name != "nt":
                os.killpg(proc.pid, signal.SIGKILL)
            else:
                proc.kill()
            proc.wait()
            rc, why = -1, f"timed out after {timeout:.0f} s (killed)"
        seconds = time.monotonic() - t0
        c = counts(junit)
    passed, failed, skipped = c if c else (0, 0, 0)
    if not why:
        if rc == 5:
            why = "collected no tests"
        elif rc != 0 and c is None:
            why = f"pytest exited {rc} without a report"
        elif rc != 0 and failed == 0 and skipped:
            why = f"pytest exited {rc}: skipped tests are not allowed (see above)"
        elif rc != 0:
            why = f"pytest exited {rc}"
        elif passed == 0:
            why = "ran no test"
    return Result(tier, not why, why or "ok", passed, failed, skipped, seconds)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    pytest_args: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, pytest_args = argv[:i], argv[i + 1:]
    names = [t.name for t in TIERS]
    p = argparse.ArgumentParser(prog="tools/run_tests.py", description="Run the test tiers in order.")
    p.add_argument("tiers", nargs="*", metavar="TIER", help=f"tiers to run (default: all): {', '.join(names)}")
    p.add_argument("--list", action="store_true", help="list the tiers and exit")
    p.add_argument("--timeout", type=float, default=1200.0, help="seconds per tier (default 1200)")
    a = p.parse_args(argv)
    if a.list:
        for t in TIERS:
            print(f"{t.name:12s} {t.tests:16s} {t.venv}")
        return 0
    unknown = [n for n in a.tiers if n not in names]
    if unknown:
        p.error(f"unknown tier(s) {', '.join(unknown)}; choose from {', '.join(names)}")
    chosen = [t for t in TIERS if not a.tiers or t.name in a.tiers]

    results = [run_tier(t, pytest_args, a.timeout) for t in chosen]

    print("\n===== test tiers =====")
    for r in results:
        print(f"{r.tier.name:12s} {'PASS' if r.ok else 'FAIL'}  {r.passed:4d} passed {r.failed:3d} failed "
              f"{r.skipped:3d} skipped  {r.seconds:6.1f} s  {r.why}")
    failed_tiers = [r.tier.name for r in results if not r.ok]
    if failed_tiers:
        print(f"FAILED tiers: {', '.join(failed_tiers)}")
    # A tier that failed with no failing test (timeout, crash, forbidden skip, no test) counts as one failure.
    failed = sum(r.failed or (0 if r.ok else 1) for r in results)
    print(f"total: {sum(r.passed for r in results)} passed, {failed} failed, "
          f"{sum(r.skipped for r in results)} skipped", flush=True)
    return 1 if failed_tiers else 0


if __name__ == "__main__":
    sys.exit(main())
