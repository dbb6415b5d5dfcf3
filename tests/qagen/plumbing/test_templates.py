"""One template writes a question and reads it back."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from qagen.plumbing.templates import Template

WHEN = Template("what did you do just {when} you {step}?", {"when": ("before", "after")})


def test_text_and_parse_are_one_template():
    q = WHEN.text(when="after", step="put the mug in the sink")
    assert q == "what did you do just after you put the mug in the sink?"
    assert WHEN.parse(q) == {"when": "after", "step": "put the mug in the sink"}
    assert WHEN.parse("what did you do just later you ran?") is None  # not one of the choices
    assert WHEN.parse("did you run?") is None
    with pytest.raises(ValueError, match="is not one of"):
        WHEN.text(when="during", step="x")


def test_literal_text_is_matched_as_written():
    t = Template("was there {a} (or {b})?")
    assert t.parse("was there a mug (or a cup)?") == {"a": "a mug", "b": "a cup"}
    assert t.parse("was there a mug or a cup?") is None


def test_a_slot_named_twice_is_an_error():
    with pytest.raises(ValueError, match="named twice"):
        Template("{x} and {x}?")


@given(st.sampled_from(("before", "after")), st.text(min_size=1).filter(lambda s: "\n" not in s))
def test_what_a_template_writes_it_reads_back(when, step):
    assert WHEN.parse(WHEN.text(when=when, step=step)) == {"when": when, "step": step}
