"""The committed JSON Schemas hold what the question-type records make of them, and a record's
rule is what holds its rows."""

from __future__ import annotations

import shutil
from dataclasses import replace

import orjson
import pytest

from qagen.plumbing import qtypes
from qagen.plumbing.jsonschemas import (
    GENERATED,
    checker,
    committed,
    load_schema,
    row_rule,
    schema_bytes,
    stale,
)
from qagen.plumbing.qtypes import SPECS, QTypeSpec

from ...scripts import ROOT, load_script

SCHEMAS = ROOT / "qagen" / "schemas"
script = load_script("scripts/schemas.py")


def test_committed_schemas_are_current():
    assert stale(SCHEMAS) == [], "the committed JSON Schemas are stale: run python scripts/schemas.py"
    assert script.main(["--check"]) == 0


def test_check_names_a_stale_file_and_the_script_rewrites_it(tmp_path, monkeypatch, capsys):
    copy = tmp_path / "schemas"
    shutil.copytree(SCHEMAS, copy)
    row = orjson.loads((copy / "qa_row.schema.json").read_bytes())
    row["properties"]["qtype"]["enum"].remove("simple_just_after")  # a record the file forgot
    del row["allOf"][3]
    (copy / "qa_row.schema.json").write_bytes(schema_bytes(row))
    assert stale(copy) == [str(copy / "qa_row.schema.json")]
    monkeypatch.setattr(script, "SCHEMAS", copy)
    assert script.main(["--check"]) == 1
    assert "qa_row.schema.json: not what the question-type records make" in capsys.readouterr().out
    assert script.main([]) == 0
    for name in GENERATED:  # back to the committed bytes, the hand-written parts kept
        assert (copy / name).read_bytes() == (SCHEMAS / name).read_bytes()


def test_every_record_has_its_rule_and_its_name_in_the_enums():
    row, manifest = committed("qa_row.schema.json"), committed("manifest.schema.json")
    assert row["properties"]["qtype"]["enum"] == list(SPECS)
    assert [c["if"]["properties"]["qtype"]["enum"] for c in row["allOf"]] == [[q] for q in SPECS]
    assert manifest["$defs"]["qtype"]["enum"] == list(SPECS)
    balance = manifest["properties"]["splits"]["additionalProperties"]["properties"]["balance"]["properties"]
    assert set(balance) == {q for q, s in SPECS.items() if s.answers in ("yes_no", "either_or")}


def _ok_row(**kw):
    base = {"question_id": "t/object_either_or/00", "split": "train", "episode_id": "t", "task_path": "a/t",
            "scene": "FloorPlan1", "task_type": "pick_and_place_simple", "qtype": "object_either_or",
            "category": "object", "question": "did you see a mug or a cup?", "answer": "mug",
            "choices": ["mug", "cup"], "objects": ["Mug", "Cup"], "high_idx": -1, "annotation_idx": -1,
            "evidence_states": [3, 4]}
    return base | kw


@pytest.mark.parametrize("broken", [
    {"objects": ["Mug"]},  # object_either_or names two object types
    {"choices": []},  # and offers two options
    {"answer": "yes"},  # whose answer is one of them, not yes/no
    {"category": "action"},
    {"high_idx": 2},  # it names no plan step
    {"split": "ood"},
    {"scene": ""},
])
def test_a_record_rule_rejects_what_breaks_it(broken):
    check = checker(load_schema("qa_row.schema.json"))
    assert check.is_valid(_ok_row())
    assert not check.is_valid(_ok_row(**broken))


def test_a_type_known_now_gets_its_rule_in_the_loaded_schema(monkeypatch):
    toy = QTypeSpec("toy_step", "action", "step", step="always", annotation="some")
    monkeypatch.setitem(qtypes.SPECS, toy.name, toy)
    row = load_schema("qa_row.schema.json")
    assert row["properties"]["qtype"]["enum"][-1] == "toy_step"
    assert row["allOf"][-1] == row_rule(toy)
    then = row_rule(toy)["then"]["properties"]
    assert then["high_idx"] == {"minimum": 0} and "annotation_idx" not in then  # "some": either
    assert then["answer"] == {"not": {"enum": ["yes", "no"]}} and then["choices"] == {"maxItems": 0}
    assert load_schema("manifest.schema.json")["$defs"]["qtype"]["enum"][-1] == "toy_step"
    assert "toy_step" not in committed("qa_row.schema.json")["properties"]["qtype"]["enum"]


def test_a_record_says_what_is_wrong_with_it():
    with pytest.raises(ValueError, match="category 'objects'"):
        QTypeSpec("x", "objects", "yes_no")
    with pytest.raises(ValueError, match="answers 'open'"):
        replace(SPECS["long_summary"], answers="open")
    with pytest.raises(KeyError, match="'nope' has no record"):
        qtypes.spec("nope")
