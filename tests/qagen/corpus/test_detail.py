"""The extended types' per-state record (``qagen.corpus.extended.detail``) from a hand-made states
and scenes table: firsts seen and near per instance, a visible type the replay named no instance
of, states without lists, rows out of order, and a state missing from an episode."""

from __future__ import annotations

import pyarrow as pa
import pytest

from qagen.corpus.extended.detail import DETAIL_STATE_COLUMNS, NEVER, UNNAMED, details_of

APPLE = "Apple|+01.00|+00.90|-02.00"
SLICE = "Apple|+01.00|+00.90|-02.00|AppleSliced_1"
CUP = "Cup|+00.50|+00.90|-01.00"
BOWL = "Bowl|+02.00|+00.90|-01.50"
LIST = pa.list_(pa.string())


def states(rows: list[tuple]) -> pa.Table:
    """(episode_id, state_idx, high_idx, visible_types, visible_object_ids, near_objects) rows."""
    cols = list(zip(*rows, strict=True))
    types = [pa.string(), pa.int32(), pa.int32(), LIST, LIST, LIST]
    return pa.table([pa.array(c, t) for c, t in zip(cols, types, strict=True)], names=DETAIL_STATE_COLUMNS)


SCENES = pa.table({"episode_id": ["a", "b", "c"],
                   "object_ids": [[APPLE, CUP, BOWL], [CUP], []],
                   "unplaced_types": [["Mug"], [], None]})


def test_firsts_per_instance_and_an_unnamed_instance_of_a_visible_type():
    rows = [  # episode a's rows given out of order: the detail sorts them
        ("a", 2, 1, None, None, [BOWL]),
        ("a", 0, 0, ["Apple", "Mug"], [APPLE], [CUP]),
        ("a", 3, 1, ["Apple", "AppleSliced"], [APPLE, SLICE], None),
        ("a", 1, 0, ["Cup"], [CUP], []),
        ("b", 0, 0, ["Cup"], [CUP], [CUP]),
    ]
    got = details_of(states(rows), SCENES, "states.parquet")
    a = got["a"]
    assert a.high_idx == (0, 0, 1, 1)
    # Mug is in view at state 0 but no visible id is a Mug: an instance the replay did not name
    assert a.first_seen == {APPLE: 0, "Mug" + UNNAMED: 0, CUP: 1, SLICE: 3}
    assert a.first_near == {APPLE: 0, "Mug" + UNNAMED: 0, CUP: 0, BOWL: 2, SLICE: 3}
    assert [a.visible[k] for k in range(len(a.visible))] == [
        frozenset({APPLE}), frozenset({CUP}), frozenset(), frozenset({APPLE, SLICE})]
    assert list(a.visible[1:3]) == [frozenset({CUP}), frozenset()]
    assert a.placed == frozenset({APPLE, CUP, BOWL}) and a.unplaced == frozenset({"Mug"})
    assert a.type_first_seen("Apple") == 0 and a.type_first_seen("Bowl") == NEVER
    assert a.type_first_near("Bowl") == 2 and a.type_first_near("Mug") == 0  # unplaced: never sure
    assert a.count_seen("Apple") == 1 and a.count_seen("Mug") is None
    assert got["b"].first_seen == {CUP: 0} and got["b"].first_near == {CUP: 0}
    # an episode of the scenes without states: nothing seen, nothing near
    c = got["c"]
    assert (c.high_idx, c.first_seen, c.first_near, len(c.visible)) == ((), {}, {}, 0)


def test_a_missing_state_names_the_file_the_episode_and_the_state():
    rows = [("a", 0, 0, [], [], []), ("a", 2, 0, [], [], [])]
    with pytest.raises(ValueError, match=r"states\.parquet: episode a: state_idx 2 where 1 was next"):
        details_of(states(rows), SCENES, "states.parquet")


def test_no_states_at_all():
    got = details_of(states([("x", 0, 0, [], [], [])]).slice(0, 0), SCENES, "states.parquet")
    assert set(got) == {"a", "b", "c"} and all(d.first_seen == {} for d in got.values())
