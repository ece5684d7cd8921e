"""Reading a small JSON file a user gives (landmarks, measurement definitions), with one-line errors."""
from __future__ import annotations

import json
from pathlib import Path

from .errors import CorruptFileError, MissingFileError


def read_json_file(path: str | Path, what: str, max_bytes: int) -> object:
    """A small JSON file parsed, with one-line errors (missing, not a file, too large, unreadable,
    not UTF-8, not JSON, NaN / Infinity, nested too deeply). ``what`` names the kind of file in them."""
    path = Path(path)

    def refuse_constant(name: str):
        # NaN / Infinity are not JSON and not numbers of a user's file; huge integers and deep nesting
        # are refused by the parser (ValueError: exceeds the limit for integer string conversion;
        # RecursionError)
        raise ValueError(f"{name} is not a number a {what} may hold")

    try:
        if not path.exists():
            raise MissingFileError("file not found", path=path)
        if not path.is_file():
            raise MissingFileError("is not a file", path=path)
        if path.stat().st_size > max_bytes:
            raise CorruptFileError(f"is {path.stat().st_size / 2**20:.1f} MB, too large for a {what}", path=path)
        text = path.read_text(encoding="utf-8")
    except OSError as e:  # no permission, a name too long...
        raise MissingFileError(f"cannot be read ({e.strerror or e})", path=path) from None
    except UnicodeDecodeError as e:
        raise CorruptFileError(f"not UTF-8 text ({e.reason} at byte {e.start})", path=path) from None
    try:
        return json.loads(text, parse_constant=refuse_constant)
    except RecursionError:
        raise CorruptFileError(f"is nested too deeply to be a {what}", path=path) from None
    except ValueError as e:
        raise CorruptFileError(f"not valid JSON ({str(e)[:160]})", path=path) from None


__all__ = ["read_json_file"]
