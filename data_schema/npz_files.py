"""The NPZ files bodycorr writes (template, shape space, correspondence; the landmark model is read
here too): a JSON header beside the arrays, written atomically, read with one-line errors.

numpy fails on a truncated or foreign NPZ in many ways (not a zip, a short read, bad compression, a
member missing, pickled data refused, a header that is not JSON); :func:`reading_npz` turns each
into one :class:`~data_schema.errors.InputError` naming the file, so no reader lists them again.
"""
from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .errors import InputError, MissingFileError, SchemaError

#: What reading a broken NPZ (or the JSON header inside it) raises.
NPZ_READ_ERRORS = (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error, RecursionError)


def write_npz(path: str | Path, header: dict, **arrays: np.ndarray) -> Path:
    """Write ``header`` (as a JSON text member ``header``) and ``arrays`` to one compressed NPZ file,
    atomically. Through a file object: numpy would add ``.npz`` to a name that lacks it."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, header=np.array(json.dumps(header)), **arrays)
    return path


@contextmanager
def reading_npz(path: str | Path, what: str, hint: str | None = None,
                error: type[InputError] = SchemaError) -> Iterator[np.lib.npyio.NpzFile]:
    """``with reading_npz(path, "template") as z:`` the open archive (no pickles); a missing file is a
    :class:`MissingFileError` ("template file not found", with ``hint``), a broken one an ``error``
    ("not a bodycorr template file (BadZipFile: ...)"), raised also for what fails in the block."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{what} file not found" if not path.exists() else "is not a file", path=path,
                               hint=hint)
    try:
        with np.load(path, allow_pickle=False) as z:
            yield z
    except InputError:
        raise
    except NPZ_READ_ERRORS as e:
        raise error(f"not a bodycorr {what} file ({type(e).__name__}: {str(e)[:120]})", path=path) from None


__all__ = ["write_npz", "reading_npz", "NPZ_READ_ERRORS"]
