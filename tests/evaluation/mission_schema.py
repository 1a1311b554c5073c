"""The mission.json schema (docs/schemas/mission.schema.json) for tests: `check(doc)`
fails naming every violation."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema

SCHEMA_PATH = Path(__file__).resolve().parents[2] / "docs" / "schemas" / "mission.schema.json"


def validator() -> jsonschema.Draft202012Validator:
    schema = json.loads(SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def check(doc: dict) -> None:
    errors = sorted(validator().iter_errors(doc), key=lambda e: list(e.absolute_path))
    assert not errors, "\n".join(f"{e.json_path}: {e.message[:300]}" for e in errors[:10])


def key_paths(doc, depth: int = 2, prefix: str = "") -> set[str]:
    """The dotted key paths of the nested dicts of `doc`, `depth` levels down, but for
    those below "truth" (what a truth source records of itself differs by source) and
    "target" (a record only where the rig knows the target: the simulator)."""
    out = set()
    if depth < 0 or not isinstance(doc, dict):
        return out
    for k, v in doc.items():
        p = f"{prefix}{k}"
        out.add(p)
        if p not in ("truth", "target"):
            out |= key_paths(v, depth - 1, p + ".")
    return out
