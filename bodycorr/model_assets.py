"""Where bodycorr's shipped landmark model lives, and loading it."""
from __future__ import annotations

from pathlib import Path

from data_schema.errors import CorruptFileError, InputError, MissingFileError

#: File name of the default landmark model inside ``bodycorr/assets``.
DEFAULT_MODEL_NAME = "default.lmnet.npz"


def default_model_path() -> Path:
    """Path of the shipped default landmark model (trained on ``bodycorr synth`` data only)."""
    return Path(__file__).resolve().parent / "assets" / DEFAULT_MODEL_NAME


def default_model():
    """The shipped default :class:`lmnet.LandmarkModel`; MissingFileError if this install has none."""
    from lmnet import LandmarkModel

    path = default_model_path()
    if not path.is_file():
        raise MissingFileError("this bodycorr installation ships no default landmark model", path=path,
                               hint="train one with 'bodycorr synth --n 300 --out DB' then "
                                    "'bodycorr train DB --out MODEL', and pass --model MODEL")
    return LandmarkModel.load(path)


def load_model(path: str | Path | None = None):
    """``LandmarkModel.load(path)``, or the default model when ``path`` is None.

    Any failure to read the file (a truncated NPZ, a header of the wrong shape) is a
    :class:`~data_schema.errors.CorruptFileError` naming the file, never a traceback.
    """
    if path is None:
        return default_model()
    import zipfile
    import zlib

    from lmnet import LandmarkModel
    try:
        p = Path(path)
        if p.is_dir():
            raise MissingFileError("is a folder, not a landmark model file", path=p)
        return LandmarkModel.load(p)
    except InputError:
        raise
    except PermissionError as e:
        raise MissingFileError(f"cannot be read ({e.strerror})", path=path) from None
    except (zipfile.BadZipFile, EOFError, zlib.error, OSError, AttributeError, KeyError, TypeError, IndexError,
            ValueError, RecursionError) as e:
        # The model reader trusts the header's shape; a foreign or truncated file breaks it in many ways.
        raise CorruptFileError(f"not a readable bodycorr landmark model ({type(e).__name__}: {str(e)[:120]})",
                               path=path, hint="give a model written by 'bodycorr train'") from None
