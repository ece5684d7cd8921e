"""The assets that ship with bodycorr (the default rigged template).

The default template is built from MakeHuman's CC0 base mesh and standard rig by
``tools/build_template.py`` and committed as ``bodycorr/assets/default.template.npz``.
"""
from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path

from data_schema.template import Template, load_template

DEFAULT_TEMPLATE_FILE = "default.template.npz"


def asset_path(name: str) -> Path:
    """Path of a file shipped in ``bodycorr/assets`` inside the installed package."""
    return Path(str(resources.files("bodycorr") / "assets" / name))


def default_template_path() -> Path:
    """Path of the default template file inside the installed package."""
    return asset_path(DEFAULT_TEMPLATE_FILE)


@functools.lru_cache(maxsize=1)
def default_template() -> Template:
    """The default rigged template (MakeHuman CC0 body, 14 landmarks, 17 bones); read once, immutable."""
    return load_template(default_template_path())


DEFAULT_SHAPE_SPACE_FILE = "default.shapespace.npz"


@functools.lru_cache(maxsize=1)
def default_shape_space():
    """The default template's shape space (PCA of the synthetic population's rest-pose bodies, built by
    ``tools/build_shape_space.py``); read once."""
    from data_schema.shape_space import load_shape_space

    return load_shape_space(asset_path(DEFAULT_SHAPE_SPACE_FILE))


def shape_space_for(template: Template):
    """The shipped shape space if it was built for ``template`` (same name and vertex count), else None."""
    space = default_shape_space()
    if space.template == template.name and len(space.mean_vertices) == len(template.vertices):
        return space
    return None


DEMO_SCAN_FILE = "demo_scan.ply"
DEMO_MAP_FILE = "demo_scan.map.npz"


def demo_scan_paths() -> tuple[Path, Path | None]:
    """The bundled demo scan (a synthetic CC0 body made by ``bodycorr.synth.make_demo_scan``) and its
    known dense map to the default template (``face``, ``bary`` per scan vertex), if shipped."""
    scan = asset_path(DEMO_SCAN_FILE)
    truth = asset_path(DEMO_MAP_FILE)
    return scan, (truth if truth.is_file() else None)
