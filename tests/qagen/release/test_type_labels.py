"""Labels and lists of types come from the records: the count of question types in the stats
table, the card's list of types, and the reference reader's rule per type (which refuses, in one
line, a type it has no rule for)."""

from __future__ import annotations

import pytest

from qagen.plumbing import qtypes
from qagen.plumbing.errors import DataError, one_line
from qagen.plumbing.qtypes import QTypeSpec, type_list
from qagen.release import readers
from qagen.release.stats import counts_table

_COUNTS = {"valid_seen": {"object_yes_no": 5, "short_summary": 2}}


@pytest.fixture
def toy():
    s = QTypeSpec("toy_opened_yes_no", "action", "yes_no", evidence="named_step")
    qtypes.add_spec(s)
    yield s.name
    qtypes.remove_spec(s.name)


def test_the_question_types_row_counts_the_types_it_sums(toy):
    lines = counts_table(_COUNTS | {"valid_seen": _COUNTS["valid_seen"] | {toy: 4}}).splitlines()
    assert "| ten question types | 9 |" in lines  # object_yes_no and the toy's rows; no summary
    assert any(line.startswith("| paper, nine question types |") for line in lines)


def test_the_row_says_nine_for_the_shipped_types():
    assert "| nine question types | 5 |" in counts_table(_COUNTS).splitlines()


def test_the_cards_list_of_types_follows_the_records(toy):
    shipped = type_list(qtypes.shipped())
    assert shipped.startswith("object yes/no and either/or; simple and complex action yes/no; ")
    assert shipped.endswith('; and, in the `ood` split, out-of-distribution yes/no questions whose answer '
                            'is always "no"')
    # a type without a family phrase goes by its name, in contract order (before the summaries)
    assert type_list([toy, "long_summary", "object_either_or"]) == (
        "object yes/no and either/or; `toy_opened_yes_no`; and, short and long summaries")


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
    assert "toy_opened_yes_no" in message and "reader rule ''" in message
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
