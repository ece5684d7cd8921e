"""Output files of the commands that write files (not result folders): replaced only if bodycorr wrote them."""
from __future__ import annotations

from pathlib import Path


def check_target(path, option: str, overwrite: bool, is_ours) -> Path:
    """Refuse (InputError) an output file that exists unless ``is_ours(path)`` says bodycorr wrote it
    and ``overwrite`` is given; also a folder, a path under a file, no permission. Returns a Path."""
    from data_schema.errors import InputError
    from data_schema.result_folder import check_output_file

    path = check_output_file(path, option=option)
    if path.exists() or path.is_symlink():
        if path.is_symlink() or not is_ours(path):
            raise InputError(f"{option} exists and is not a file bodycorr wrote; refusing to replace it", path=path,
                             hint=f"choose another {option}")
        if not overwrite:
            raise InputError(f"{option} exists", path=path, hint="pass --overwrite to replace it")
    return path
