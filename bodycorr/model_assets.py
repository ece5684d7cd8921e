"""Where bodycorr's shipped landmark model lives, and loading it."""
from __future__ import annotations

from pathlib import Path

from data_schema.errors import MissingFileError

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
    """``LandmarkModel.load(path)``, or the default model when ``path`` is None."""
    if path is None:
        return default_model()
    from lmnet import LandmarkModel
    return LandmarkModel.load(path)
