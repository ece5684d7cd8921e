"""JSON Schemas of bodycorr's file formats (``data_schema/schemas/*.schema.json``) and validation."""
from __future__ import annotations

import json
from functools import cache
from importlib import resources

import jsonschema

from .errors import SchemaError


@cache
def load_schema(name: str) -> dict:
    """The JSON Schema named ``name`` (e.g. ``"landmarks"``)."""
    text = resources.files("data_schema").joinpath("schemas", f"{name}.schema.json").read_text()
    return json.loads(text)


@cache
def _registry():
    from referencing import Registry, Resource

    resources_ = []
    for entry in resources.files("data_schema").joinpath("schemas").iterdir():
        if entry.name.endswith(".schema.json"):
            schema = json.loads(entry.read_text())
            resources_.append((schema["$id"], Resource.from_contents(schema)))
    return Registry().with_resources(resources_)


def validate(document: object, name: str, path: object | None = None) -> None:
    """Raise :class:`SchemaError` naming the first problem if ``document`` breaks schema ``name``."""
    validator = jsonschema.Draft202012Validator(load_schema(name), registry=_registry())
    errors = sorted(validator.iter_errors(document), key=lambda e: list(e.path))
    if errors:
        e = errors[0]
        where = "/".join(str(p) for p in e.path) or "top level"
        raise SchemaError(f"does not follow the {name} format at {where}: {e.message}", path=path)
