"""Atomic file writes: a file bodycorr writes is either what it was before or complete, never half-written.

Every writer goes through :func:`atomic_path`: the data goes to a temporary file in the same folder
(so the final rename stays on one file system and is atomic), which replaces the target only when
the write has finished; if the write raises, the temporary file is removed and the target is left
alone. A killed process leaves at most a hidden ``.<name>.<random>.tmp<suffix>`` file behind. Files get
the user's umask (0644 under umask 022), not ``mkstemp``'s private 0600.

(The standard library has the pieces — ``tempfile.mkstemp`` and ``os.replace`` — but no helper
that joins them with clean-up on failure and keeps the file name's suffix, which trimesh, numpy's
``savez`` and matplotlib use to pick the format; hence these few lines.)
"""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

#: Modes a plain ``open()`` / ``mkdir()`` would ask for; the user's umask is taken off them.
FILE_MODE = 0o666
FOLDER_MODE = 0o777
_UMASK_LOCK = threading.Lock()


def current_umask() -> int:
    """The process's umask (reading it means setting it, so briefly under a lock)."""
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def apply_umask(path: str | Path, folder: bool = False) -> None:
    """Give ``path`` the mode a normal ``open``/``mkdir`` would: ``mkstemp``/``mkdtemp`` create
    0600/0700 (private) files, which colleagues on a shared disk could not read."""
    os.chmod(path, (FOLDER_MODE if folder else FILE_MODE) & ~current_umask())


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to ``path``, with ``path``'s suffix, renamed over ``path`` when the
    ``with`` block ends normally and deleted when it raises. The folder is created if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    try:
        apply_umask(tmp)
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_text(path: str | Path, text: str, *, fsync: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; ``fsync``: also flush it to the disk before
    the rename (for files that record finished work, such as a batch manifest)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
    return path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


def write_json(path: str | Path, doc, *, fsync: bool = False) -> Path:
    """Write ``doc`` as indented JSON to ``path`` atomically (see :func:`write_text`)."""
    return write_text(path, json.dumps(doc, indent=1), fsync=fsync)
