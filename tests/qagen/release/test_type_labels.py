"""Labels and lists of types come from the records: the count of question types in the stats
table and the card's list of types (the reader's rule per type: tests/qagen/evaluate/test_reader_rules.py)."""

from __future__ import annotations

from qagen.plumbing import qtypes
from qagen.plumbing.qtypes import type_list
from qagen.release.stats import counts_table

_COUNTS = {"valid_seen": {"object_yes_no": 5, "short_summary": 2}}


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
