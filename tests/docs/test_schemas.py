"""Every schema in docs/schemas is a valid draft 2020-12 schema and has its format page in
docs/formats naming each of its top-level keys; the files the commands write are checked
against them in the commands' own tests (test_experiment_cmd, test_realism_budget,
test_validate_cmd, test_render_cmd, test_dataset_cmd)."""

import json

import pytest

from tests.docs.schema_check import ROOT, SCHEMAS, validator

NAMES = ("capture", "experiment", "budget", "validation", "mission")


@pytest.mark.parametrize("name", NAMES)
def test_schema_is_valid_and_documented(name):
    v = validator(name)
    schema = v.schema
    const = schema["properties"]["schema"]["const"]
    page = (ROOT / "docs" / "formats" / f"{name}.md").read_text()
    assert const in page and f"docs/schemas/{name}.schema.json" in page
    missing = [k for k in schema["properties"] if f"`{k}`" not in page]
    assert not missing, f"docs/formats/{name}.md does not name {missing}"


def test_every_schema_file_is_one_of_them():
    # each schema file is checked above (a new one must join NAMES), and each name has one
    assert {p.name for p in SCHEMAS.glob("*.schema.json")} == {f"{n}.schema.json" for n in NAMES}
    for p in SCHEMAS.glob("*.schema.json"):
        json.loads(p.read_text())  # parses
