"""Where the training data lives: unpack the archive once, list its takes.

    python -m training.data_access            # prints the folder holding dataset-1/ and dataset-2/

The archive is ``<repo>/../shared/data/bandai-namco-train.tar.xz`` unless the
environment variable ``PHASEBETWEEN_DATA_ARCHIVE`` names another one. It is
unpacked into the git-ignored ``<repo>/.cache/data/<archive name>/``, the
first time only: a stamp inside the unpacked folder records the archive's size,
mtime and SHA-256, and the archive is unpacked again only when it changed.
Unpacking goes to a temporary folder that is renamed into place when complete,
so an interrupted run never leaves a half-unpacked dataset behind.

Standard library only (no numpy, no torch).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import sys
import tarfile
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ARCHIVE_ENV = "PHASEBETWEEN_DATA_ARCHIVE"
DEFAULT_ARCHIVE = REPO.parent / "shared" / "data" / "bandai-namco-train.tar.xz"
CACHE_DIR = REPO / ".cache" / "data"
PARTS = ("dataset-1", "dataset-2")
STAMP_NAME = ".unpacked-from.json"


def archive_path() -> Path:
    """The training-data archive: ``$PHASEBETWEEN_DATA_ARCHIVE`` or the default beside the repository."""
    return Path(os.environ.get(ARCHIVE_ENV) or DEFAULT_ARCHIVE).expanduser().resolve()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _stat_key(path: Path) -> dict:
    st = path.stat()
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _archive_name(archive: Path) -> str:
    name = archive.name
    for suffix in (".tar.xz", ".tar.gz", ".tar.bz2", ".tgz", ".txz", ".tar"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return archive.stem


def _read_stamp(folder: Path) -> dict | None:
    try:
        return json.loads((folder / STAMP_NAME).read_text())
    except (OSError, ValueError):
        return None


def _is_current(folder: Path, archive: Path, key: dict) -> bool:
    """True if ``folder`` was unpacked from this archive (size+mtime, else full SHA-256 as tie-break)."""
    stamp = _read_stamp(folder)
    if not stamp or stamp.get("size") != key["size"]:
        return False
    if stamp.get("mtime_ns") == key["mtime_ns"]:
        return True
    # Same size, other mtime (e.g. a fresh copy of the same archive): compare contents, remember the mtime.
    if stamp.get("sha256") != _sha256(archive):
        return False
    (folder / STAMP_NAME).write_text(json.dumps({**stamp, **key}, indent=1))
    return True


def _data_folder(top: Path) -> Path:
    """The folder under ``top`` that holds the dataset parts (``top`` itself or its single subfolder)."""
    if any((top / p).is_dir() for p in PARTS):
        return top
    subs = [d for d in top.iterdir() if d.is_dir()]
    if len(subs) == 1 and any((subs[0] / p).is_dir() for p in PARTS):
        return subs[0]
    raise ValueError(f"the archive holds none of {', '.join(p + '/' for p in PARTS)} at its top")


def _extract(archive: Path, dest: Path) -> None:
    with tarfile.open(archive) as tar:
        if hasattr(tarfile, "data_filter"):
            tar.extractall(dest, filter="data")
            return
        for m in tar.getmembers():  # Python < 3.11.4: no extraction filters
            if m.name.startswith(("/", "\\")) or ".." in Path(m.name).parts or not (m.isfile() or m.isdir()):
                raise ValueError(f"unsafe member in {archive.name}: {m.name}")
        tar.extractall(dest)


def dataset_root(archive: str | os.PathLike | None = None, cache_dir: str | os.PathLike | None = None) -> Path:
    """Unpack the training archive if needed; return the folder that holds ``dataset-1/`` and ``dataset-2/``.

    ``archive`` defaults to :func:`archive_path`, ``cache_dir`` to ``<repo>/.cache/data``.
    Raises FileNotFoundError (saying how to point at the archive) if it does not exist.
    """
    archive = Path(archive).resolve() if archive is not None else archive_path()
    cache = Path(cache_dir) if cache_dir is not None else CACHE_DIR
    if not archive.is_file():
        raise FileNotFoundError(
            f"training data archive not found: {archive}\n"
            f"Put bandai-namco-train.tar.xz at {DEFAULT_ARCHIVE} or set {ARCHIVE_ENV} to its path.")
    key = _stat_key(archive)
    final = cache / _archive_name(archive)
    if _is_current(final, archive, key):
        return final

    cache.mkdir(parents=True, exist_ok=True)
    print(f"data_access: unpacking {archive.name} into {final} (once) ...", file=sys.stderr, flush=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".unpack-{final.name}-", dir=cache))
    try:
        _extract(archive, tmp)
        data = _data_folder(tmp)
        data.chmod(0o755)  # mkdtemp makes it private
        stamp = {**key, "sha256": _sha256(archive), "archive": str(archive)}
        (data / STAMP_NAME).write_text(json.dumps(stamp, indent=1))
        old = None
        if final.exists():
            old = cache / f".old-{final.name}-{os.getpid()}"
            os.replace(final, old)
        try:
            os.replace(data, final)
        except OSError:
            if old is not None:
                os.replace(old, final)
                old = None
            if not _is_current(final, archive, key):  # not another process that won the race
                raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


@dataclasses.dataclass(frozen=True)
class Take:
    """One motion-capture take: ``name`` is the file stem, ``path`` the ``.bvh``, labels as names."""

    name: str
    path: Path
    content: str
    style: str
    part: str


def _label_names(cfg: Path, kind: str, part: str) -> list[str]:
    """Label names of ``cfg/{kind}_label.txt`` in order, without the ``<part>_`` prefix."""
    lines = (cfg / f"{kind}_label.txt").read_text(encoding="utf-8").splitlines()
    return [ln.strip().removeprefix(part + "_") for ln in lines if ln.strip()]


def take_label(bvh_path: str | os.PathLike, kind: str) -> str:
    """A take's ``kind`` label ("content" or "style") from its sibling ``.json`` and ``cfg/{kind}_label.txt``,
    without the ``<part>_`` prefix; '' when either file is missing or does not name one."""
    path = Path(bvh_path)
    js, cfg = path.with_suffix(".json"), path.parent / "cfg"
    if not (js.is_file() and (cfg / f"{kind}_label.txt").is_file()):
        return ""
    try:
        return _label_names(cfg, kind, path.parent.name)[json.loads(js.read_text(encoding="utf-8"))[kind]]
    except (ValueError, KeyError, IndexError, TypeError):
        return ""


def list_takes(root: str | os.PathLike) -> list[Take]:
    """Every take under ``root`` (from :func:`dataset_root`), sorted by name, labels from its JSON + cfg/."""
    root = Path(root)
    takes = []
    for part in PARTS:
        folder = root / part
        if not folder.is_dir():
            continue
        contents = _label_names(folder / "cfg", "content", part)
        styles = _label_names(folder / "cfg", "style", part)
        for js in sorted(folder.glob("*.json")):
            label = json.loads(js.read_text(encoding="utf-8"))
            bvh = js.with_suffix(".bvh")
            if not bvh.is_file():
                raise FileNotFoundError(f"{js} has no matching {bvh.name}")
            c, s = label.get("content"), label.get("style")
            if not (isinstance(c, int) and 0 <= c < len(contents) and isinstance(s, int) and 0 <= s < len(styles)):
                raise ValueError(f"{js}: labels {label} are outside cfg/ ({len(contents)} contents, "
                                 f"{len(styles)} styles)")
            takes.append(Take(js.stem, bvh, contents[c], styles[s], part))
    if not takes:
        raise FileNotFoundError(f"no takes under {root} (expected {' or '.join(PARTS)} with .json labels)")
    return sorted(takes, key=lambda t: t.name)


def main() -> int:
    try:
        print(dataset_root())
    except (FileNotFoundError, ValueError, tarfile.TarError) as e:
        print(f"data_access: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
