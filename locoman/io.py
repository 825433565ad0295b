"""Atomic file writes: write to a temporary file in the target folder, then rename it into place, so that an
interrupted job never leaves a half-written output (and never clobbers the previous one); and a JSON file updated in
place under a file lock, so that jobs side by side each add their results to it."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)`` to produce the file, then move it to ``path``; returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes files private; give the usual permissions
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def update_json(path: str | os.PathLike, update: Callable[[dict], dict]) -> dict:
    """Replace the JSON object at ``path`` ({} if there is none) by ``update(it)``, under a file lock (``path`` with
    the suffix ``.lock``; ``filelock`` comes with the ``[planner]`` extra, which the benchmarks that use this need)
    and atomically; returns what was written."""
    import filelock

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with filelock.FileLock(str(path.with_suffix(".lock"))):
        out = update(json.loads(path.read_text()) if path.exists() else {})
        text = json.dumps(out, indent=2)
        atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    return out
