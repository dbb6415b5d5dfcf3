"""The row schema: Parquet round trip, and the vectorised checks agree with jsonschema."""

from __future__ import annotations

import orjson
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from qagen.corpus.build import write_shards
from qagen.plumbing.jsonschemas import checker
from qagen.plumbing.schema import QA_ARROW_SCHEMA, QTYPES
from qagen.release.validate import Report, arrow_schema_of, check_rows, load_schema

ROW = load_schema("qa_row.schema.json")
CHECK = checker(ROW)  # patterns as ECMA-262 reads them, as the vectorised check does
text = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=30)
rows = st.fixed_dictionaries({
    "question_id": st.one_of(text, st.from_regex(r"\Atrial_T[0-9]{3}/[a-z_]{3,20}/[0-9]{2}\Z")),
    "split": st.sampled_from(["train", "valid_seen", "valid_unseen", "ood", "test"]),
    "episode_id": st.one_of(st.just(""), st.from_regex(r"\Atrial_T[0-9]{3}\Z"), text),
    "task_path": text,
    "scene": st.sampled_from(["", "FloorPlan1", "Floorplan2"]),
    "task_type": st.sampled_from(["", "pick_and_place_simple", "nap"]),
    "qtype": st.sampled_from(list(QTYPES) + ["other"]),
    "category": st.sampled_from(["object", "action", "temporal", "summary", "ood", "x"]),
    "question": st.one_of(text, st.sampled_from(["was there a mug?", "did you go?", "narrate what you did."]),
                          st.just("x" * 3)),
    "answer": st.one_of(st.sampled_from(["yes", "no", "mug", ""]), text),
    "choices": st.lists(st.sampled_from(["mug", "cup", ""]), max_size=3),
    "objects": st.lists(st.sampled_from(["Mug", "Cup", "mug"]), max_size=3),
    "high_idx": st.integers(-3, 5),
    "annotation_idx": st.integers(-3, 5),
    "evidence_states": st.lists(st.integers(-2, 60), max_size=4),
})


def test_json_schema_describes_the_arrow_schema():
    assert arrow_schema_of(ROW).equals(QA_ARROW_SCHEMA)


def test_a_release_is_held_to_the_columns_its_rules_list():
    """releases/v1..v4 predate evidence_states: their rules list the columns without it, and
    their shards are that schema."""
    from pathlib import Path

    import pytest

    from qagen.plumbing.releases import release_dirs, release_rules
    from qagen.plumbing.schema import EVIDENCE_COLUMN, QA_COLUMNS, qa_arrow_schema, stored_columns
    from qagen.release.validate import row_schema_of

    old = [c for c in QA_COLUMNS if c != EVIDENCE_COLUMN]
    assert arrow_schema_of(row_schema_of(ROW, old)).equals(qa_arrow_schema(old))
    assert arrow_schema_of(row_schema_of(ROW, list(QA_COLUMNS))).equals(QA_ARROW_SCHEMA)
    with pytest.raises(ValueError, match="no column nonsense"):
        row_schema_of(ROW, old + ["nonsense"])
    for rel in release_dirs(Path(__file__).resolve().parents[3] / "releases"):
        m = orjson.loads((rel / "manifest.json").read_bytes())
        rules = release_rules(rel, m)
        # from generator 7 the analysis columns are the annotations config's, row for row
        questions, annotations = stored_columns(rules["columns"], rules.get("annotations", ()))
        shard = rel / m["shards"][0]["path"]
        assert pq.read_schema(shard).remove_metadata().equals(qa_arrow_schema(questions)), rel.name
        if annotations:
            paired = rel / m["annotation_shards"][0]["path"]
            assert pq.read_schema(paired).remove_metadata().equals(qa_arrow_schema(annotations)), rel.name


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(rows, min_size=1, max_size=8))
def test_parquet_round_trip(tmp_path, batch):
    batch = sorted(batch, key=lambda r: r["question_id"])
    table = pa.Table.from_pylist(batch, schema=QA_ARROW_SCHEMA)
    shards = write_shards(tmp_path, "train", table)
    back = pq.read_table(tmp_path / shards[0]["path"])
    assert back.schema.remove_metadata().equals(QA_ARROW_SCHEMA)
    assert back.to_pylist() == batch


# One valid row per question type, written out from releases/v6 (valid_seen and ood), so the
# property below starts from rows both validators must accept; each example changes one field.
_EP = "trial_T20190906_162502_940304"
_EPISODE = dict(split="valid_seen", episode_id=_EP, scene="FloorPlan405", task_type="pick_and_place_simple",
                task_path=f"pick_and_place_simple-Cloth-None-BathtubBasin-405/{_EP}")
_OOD = dict(split="ood", episode_id="", scene="", task_type="", task_path="")


def _valid(qtype, category, question, answer, choices=(), objects=(), high=-1, ann=-1, evidence=(),
           where=None):
    ep = (where or _EPISODE)["episode_id"] or "ood"
    return {"question_id": f"{ep}/{qtype}/00", **(where or _EPISODE), "qtype": qtype, "category": category,
            "question": question, "answer": answer, "choices": list(choices), "objects": list(objects),
            "high_idx": high, "annotation_idx": ann, "evidence_states": list(evidence)}


VALID_ROWS = [
    _valid("object_yes_no", "object", "was there a plunger?", "yes", objects=["Plunger"], evidence=[19, 20]),
    _valid("object_either_or", "object", "was there a side table or a plunger?", "plunger",
           choices=["side table", "plunger"], objects=["SideTable", "Plunger"], evidence=[19, 20, 21]),
    _valid("simple_action_yes_no", "action", "did you put the cloth in the drawer?", "no"),
    _valid("complex_action_yes_no", "action", "did you put the red rag into the bathtub?", "yes",
           high=3, ann=4, evidence=[27, 28]),
    _valid("simple_action_either_or", "action", "did you pick up the toilet paper or pick up the cloth?",
           "pick up the cloth", choices=["pick up the toilet paper", "pick up the cloth"], high=1,
           evidence=[11, 12, 13]),
    _valid("simple_just_before", "temporal", "what did you do just before you pick up the cloth?",
           "go to the cabinet", high=1, evidence=[0, 1, 2]),
    _valid("complex_just_before", "temporal", "what did you do just before you open the bottom left "
           "cupboard and take the rag from inside, then close the cupboard?", "go to the cabinet", high=1,
           ann=5, evidence=[0, 1, 2]),
    _valid("simple_just_after", "temporal", "what did you do just after you go to the cabinet?",
           "pick up the cloth", high=0, evidence=[11, 12, 13]),
    _valid("complex_just_after", "temporal", "what did you do just after you pick up the rag?",
           "go to the bathtub basin", high=1, ann=2, evidence=[14, 15]),
    _valid("short_summary", "summary", "summarize what you did.",
           "move the red cloth from the cabinet to the tub", ann=0, evidence=range(29)),
    _valid("long_summary", "summary", "narrate what you did.", "go to the cabinet, pick up the cloth, go to "
           "the bathtub basin, put the cloth in the bathtub basin", evidence=range(29)),
    _valid("ood_ordinary", "ood", "did you water the plants?", "no", where=_OOD),
    _valid("ood_extraordinary", "ood", "did you learn german?", "no", where=_OOD),
]
INT32 = st.integers(-(2**31), 2**31 - 1)


def _seen(field: str) -> list:
    """The values the valid rows hold in ``field``: moved to another type, often still valid."""
    return [r[field] for r in VALID_ROWS]


def _strings(field: str, *more: str, pattern: str | None = None):
    tries = [st.sampled_from(_seen(field) + list(more)), text]
    if pattern:
        tries.append(st.from_regex(pattern, fullmatch=True))
    return st.one_of(*tries)


NEW_VALUE = {
    "question_id": _strings("question_id", "a/b/1", "a/Object/00", "a//00", "ood/ood_ordinary/000",
                            pattern=r"[a-z_]{1,8}/[a-z_]{1,12}/[0-9]{1,3}"),
    "split": _strings("split", "train", "valid_unseen", "test", "Valid", "a-b", ""),
    "episode_id": _strings("episode_id", "trial T1", "trial_T1.2-x", "é"),
    "task_path": st.one_of(_strings("task_path"), st.sampled_from(["x" * 400, "x" * 401])),
    "scene": _strings("scene", "Floor Plan1", "FloorPlan1", "a.b-c_d"),
    "task_type": _strings("task_type", "pick_two_obj_and_place", "pick up"),
    "qtype": st.sampled_from(list(QTYPES) + ["other", ""]),
    "category": st.sampled_from(["object", "action", "temporal", "summary", "ood", "x", ""]),
    "question": _strings("question", "ab?", "abc", "was there a Mug?", "did you go?\n", "did you go",
                         "..?"),
    "answer": _strings("answer", "yes", "no", "mug", "", "Mug", "a\nb"),
    "choices": st.one_of(st.sampled_from(_seen("choices")),
                         st.lists(st.sampled_from(["mug", "cup", "", "Cup", "pick up the cloth"]),
                                  max_size=3)),
    "objects": st.one_of(st.sampled_from(_seen("objects")),
                         st.lists(st.sampled_from(["Mug", "Cup", "mug", "SideTable", "Side Table", ""]),
                                  max_size=3)),
    "high_idx": st.one_of(st.integers(-3, 5), INT32),
    "annotation_idx": st.one_of(st.integers(-3, 5), INT32),
    "evidence_states": st.lists(st.one_of(st.integers(-2, 60), INT32), max_size=4),
}
_field_and_value = st.sampled_from(sorted(NEW_VALUE)).flatmap(lambda f: st.tuples(st.just(f), NEW_VALUE[f]))
mutations = st.tuples(st.sampled_from(range(len(VALID_ROWS))), _field_and_value)


def _accepts(check, row: dict) -> bool:
    report = Report("mem")
    check(pa.Table.from_pylist([row], schema=QA_ARROW_SCHEMA), ROW, report, "mem")
    return report.ok


def _agrees_on(check, mutation) -> None:
    """``check`` accepts the valid row and agrees with jsonschema on the row with one field changed."""
    i, (field, value) = mutation
    base = VALID_ROWS[i]
    assume(value != base[field])
    assert CHECK.is_valid(base) and _accepts(check, base), (base["qtype"], list(CHECK.iter_errors(base)))
    row = {**base, field: value}
    assert _accepts(check, row) == CHECK.is_valid(row), (field, value,
                                                         [e.message for e in CHECK.iter_errors(row)])


@settings(max_examples=300, deadline=None)
@given(mutations)
@example((0, ("question", "did you go?\n")))  # a final newline: "$" is the end of the text (ECMA-262)
@example((0, ("episode_id", "trial_T123\n")))
def test_vectorised_row_check_agrees_with_jsonschema(mutation):
    _agrees_on(check_rows, mutation)


def test_a_final_newline_breaks_a_pattern_for_both_checks():
    import jsonschema

    ends_in_newline = {**VALID_ROWS[0], "question": VALID_ROWS[0]["question"] + "\n"}
    assert not CHECK.is_valid(ends_in_newline) and not _accepts(check_rows, ends_in_newline)
    assert jsonschema.Draft202012Validator(ROW).is_valid(ends_in_newline)  # Python's "$": why checker exists


def test_the_valid_rows_cover_every_type_and_the_mutations_reach_both_verdicts():
    assert sorted(r["qtype"] for r in VALID_ROWS) == sorted(QTYPES)
    verdicts = set()

    @settings(max_examples=200, deadline=None, database=None)
    @given(mutations)
    def draw(mutation):
        i, (field, value) = mutation
        verdicts.add(CHECK.is_valid({**VALID_ROWS[i], field: value}))

    draw()
    assert verdicts == {True, False}


def _reject_all(table, row_schema, report, where):
    report.add(f"{where}: every row refused")


def _accept_all(table, row_schema, report, where):
    pass


def _reject_changed(table, row_schema, report, where):
    """Accepts exactly the valid rows above: fails the property only if some change keeps a row valid."""
    if table.to_pylist()[0] not in VALID_ROWS:
        report.add(f"{where}: not one of the valid rows")


@pytest.mark.parametrize("broken", [_reject_all, _accept_all, _reject_changed])
def test_a_broken_row_check_fails_the_property(broken):
    prop = settings(max_examples=400, deadline=None, database=None)(given(mutations)(
        lambda mutation: _agrees_on(broken, mutation)))
    with pytest.raises(AssertionError):
        prop()
