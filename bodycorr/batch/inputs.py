"""The scans of a batch: files, folders and glob patterns expanded into uniquely named inputs."""
from __future__ import annotations

import glob
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from data_schema.errors import MissingFileError
from data_schema.result_folder import TMP_INFIX
from data_schema.scan import SCAN_SUFFIXES

#: How many times colliding ids grow by one parent folder before a counter settles the rest.
_MAX_ID_DEPTH = 64


@dataclass(frozen=True)
class BatchInput:
    """One scan of a batch: its id (the name of its result folder) and its file."""

    id: str
    path: str


def _is_glob(text: str) -> bool:
    return any(c in text for c in "*?[")


def collect_inputs(inputs: Iterable[str | os.PathLike], *, recursive: bool = True,
                   exclude: Iterable[str | os.PathLike] = ()) -> list[BatchInput]:
    """Expand files, folders and glob patterns into a list of uniquely named scans.

    Parameters
    ----------
    inputs : file paths (taken whatever their suffix: a wrong format is recorded as that scan's
        failure), folders (searched for .ply/.obj/.off/.stl files, recursively unless
        ``recursive=False``) and glob patterns (``**`` matches sub-folders).
    exclude : folders whose contents are never taken (the batch's own output folder).

    Returns
    -------
    list of BatchInput in the order given (folder and glob matches sorted), each file once; ids are
    the file stems, made unique by prefixing parent folder names (``a/x.ply``, ``b/x.ply`` ->
    ``a_x``, ``b_x``) and, failing that, a counter.

    Raises
    ------
    MissingFileError if an input path does not exist, or a pattern or folder matches no scan file.
    """
    excluded = [Path(p).resolve() for p in exclude]

    def keep(p: Path) -> bool:
        rp = p.resolve()
        return not any(rp == e or e in rp.parents for e in excluded)

    files: list[Path] = []
    for raw in inputs:
        text = str(raw)
        p = Path(text).expanduser()
        if p.is_dir():
            it = p.rglob("*") if recursive else p.glob("*")
            found = sorted(q for q in it if q.is_file() and q.suffix.lower() in SCAN_SUFFIXES and keep(q)
                           and TMP_INFIX not in str(q.relative_to(p)))
            if not found:
                raise MissingFileError(f"folder holds no {'/'.join(s[1:].upper() for s in SCAN_SUFFIXES)} files"
                                       + ("" if recursive else " (not searched recursively)"), path=p)
            files += found
        elif p.is_file():
            files.append(p)
        elif _is_glob(text):
            found = sorted(Path(q) for q in glob.glob(os.path.expanduser(text), recursive=True))
            found = [q for q in found if q.is_file() and keep(q)]
            if not found:
                raise MissingFileError("pattern matches no file", path=text,
                                       hint="quote the pattern or check the folder")
            files += found
        else:
            raise MissingFileError("file not found", path=text)
    seen: set[Path] = set()
    unique: list[Path] = []
    for f in files:
        r = f.resolve()
        if r not in seen:
            seen.add(r)
            unique.append(f)
    ids = make_ids(unique)
    return [BatchInput(i, str(p)) for i, p in zip(ids, unique, strict=True)]


def _safe(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._")
    return s or "scan"


def make_ids(paths: Sequence[str | os.PathLike]) -> list[str]:
    """Unique folder-safe ids from file stems (parent folders prefixed where stems collide)."""
    parts = [Path(p).resolve().parts for p in paths]
    depth = [1] * len(paths)

    def name(k: int) -> str:
        pp = parts[k]
        stem = Path(pp[-1]).stem
        return _safe("_".join([*pp[-depth[k]:-1], stem])) if depth[k] > 1 else _safe(stem)

    for _ in range(_MAX_ID_DEPTH):
        names = [name(k) for k in range(len(paths))]
        groups: dict[str, list[int]] = {}
        for k, n in enumerate(names):
            groups.setdefault(n.lower(), []).append(k)
        clash = [ks for ks in groups.values() if len(ks) > 1]
        grown = False
        for ks in clash:
            for k in ks:
                if depth[k] < len(parts[k]):
                    depth[k] += 1
                    grown = True
        if not clash or not grown:
            break
    names = [name(k) for k in range(len(paths))]
    out, used = [], set()
    for n in names:
        cand, c = n, 2
        while cand.lower() in used:
            cand, c = f"{n}-{c}", c + 1
        used.add(cand.lower())
        out.append(cand)
    return out
