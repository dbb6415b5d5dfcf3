"""The reference reader's rule per type comes from the type's record: a shipped type is read by
the rule it names, a type without one is refused in one line, and a new type's module adds its own."""

from __future__ import annotations

import pytest

from qagen.evaluate import readers
from qagen.plumbing import qtypes
from qagen.plumbing.errors import DataError, one_line
from qagen.plumbing.qtypes import QTypeSpec


def test_each_type_is_read_by_the_rule_its_record_names():
    rec = {"qtype": "object_yes_no", "question": "was there a mug?", "choices": [],
           "episode": "step 1: walk ahead; saw mug, table"}
    assert readers.answer(rec) == "yes"
    assert readers.answer(rec | {"question": "was there a fork?"}) == "no"
    assert readers.answer(rec | {"qtype": "ood_ordinary"}) == "no"


def test_a_type_without_a_rule_is_refused_in_one_line(toy):
    rec = {"qtype": toy, "question": "did you open the fridge?", "choices": [], "episode": ""}
    with pytest.raises(DataError) as e:
        readers.answer(rec)
    code, message = one_line(e.value)
    assert code == 1 and "\n" not in message
    assert "toy_opened_yes_no" in message and "has no reader rule" in message
    with pytest.raises(DataError, match="'nobody_yes_no', which has no record"):
        readers.answer(rec | {"qtype": "nobody_yes_no"})


def test_a_new_types_module_adds_its_rule(toy, monkeypatch):
    monkeypatch.setitem(qtypes.SPECS, toy, QTypeSpec(toy, "action", "yes_no", reader="toy_opened"))
    monkeypatch.delitem(readers.RULES, "toy_opened", raising=False)

    def opened(r, steps):
        what = r["question"][len("did you open "):-1]
        return "yes" if any(f"open {what}" in s.actions for s in steps) else "no"

    readers.add_rule("toy_opened", opened)
    rec = {"qtype": toy, "question": "did you open the fridge?", "choices": [],
           "episode": "step 1: open the fridge, close the fridge; saw fridge"}
    assert readers.answer(rec) == "yes"
    assert readers.answer(rec | {"episode": ""}) == "no"
    with pytest.raises(ValueError, match="already exists"):
        readers.add_rule("toy_opened", lambda r, steps: "")
    del readers.RULES["toy_opened"]
