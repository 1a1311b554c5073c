"""Checking what a command wrote against its JSON Schema in docs/schemas (jsonschema,
draft 2020-12), for the tests of the commands that write each format."""

from __future__ import annotations

import copy
import json
from functools import cache
from pathlib import Path

import jsonschema

ROOT = Path(__file__).resolve().parents[2]
SCHEMAS = ROOT / "docs" / "schemas"


@cache
def validator(name: str) -> jsonschema.Draft202012Validator:
    """The validator of docs/schemas/NAME.schema.json (the schema itself checked first)."""
    schema = json.loads((SCHEMAS / f"{name}.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def problems(doc, name: str) -> list[str]:
    """Where `doc` breaks the schema NAME (empty: it conforms)."""
    return [
        f"{'/'.join(map(str, e.absolute_path)) or '(top)'}: {e.message}"
        for e in validator(name).iter_errors(doc)
    ]


def assert_conforms(doc, name: str) -> None:
    bad = problems(doc, name)
    assert not bad, f"{name}.schema.json: " + "; ".join(bad[:5])


def assert_rejects(doc, name: str, path: list, value=None, delete: bool = False) -> None:
    """The schema catches `doc` with the item at `path` set to `value` (or deleted): the
    check can fail where the file goes wrong."""
    bad = copy.deepcopy(doc)
    node = bad
    for k in path[:-1]:
        node = node[k]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    assert problems(bad, name), f"{name}.schema.json accepts {path} = {value!r}"
