"""The states table from columns: the same table as one built row by row, for any states; the
geometry replay's columns keep the rules of a state's visible sets."""

from __future__ import annotations

import orjson
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qagen.sources.episode import Episode
from qagen.sources.ingest import read_episodes
from replay import run_replay
from replay.base import StateRow, object_type
from replay.geometry import replay_episode
from replay.run import layout_of
from replay.tables import STATES_SCHEMA, StateColumns, states_columns, states_table

from .handmade import APPLE, COUNTER, KNIFE, LAYOUT, episode, fetch_apple, low

_IDS = [f"{t}|+0{i}.00|+00.90|-01.25" for t in ("Apple", "Mug", "Cabinet", "Fridge") for i in range(3)]
_ids = st.lists(st.sampled_from(_IDS), unique=True, max_size=6).map(lambda x: tuple(sorted(x)))
_pixel = st.floats(-1e3, 1e3, allow_nan=False, width=32)


@st.composite
def _rows(draw) -> list[StateRow]:
    n = draw(st.integers(0, 6))
    out = []
    for k in range(n):
        seen = draw(_ids)
        out.append(StateRow(
            k, draw(st.integers(0, 5)), draw(st.sampled_from(["MoveAhead", "PickupObject", "End"])),
            *draw(st.tuples(*[_pixel] * 5)), seen, tuple(sorted({object_type(i) for i in seen})),
            draw(st.none() | st.tuples(_pixel, _pixel)), draw(st.none() | st.tuples(*[_pixel] * 4)),
            tuple(sorted(set(seen) | set(draw(_ids))))))
    return out


def _row_by_row(episodes: list[tuple[str, list[StateRow]]], split: str = "train") -> pa.Table:
    """The reference: every state a dict, as the table's columns name them."""
    rows = []
    for eid, states in sorted(episodes, key=lambda e: e[0]):
        for s in states:
            d = s._asdict()
            u, v = d.pop("target_xy") or (None, None)
            rows.append({**d, "episode_id": eid, "split": split, "target_u": u, "target_v": v,
                         "near_objects": list(d.pop("near_object_ids")),
                         "target_bbox": list(s.target_bbox) if s.target_bbox else None})
    return pa.Table.from_pylist(rows, schema=STATES_SCHEMA)


@settings(max_examples=60, deadline=None)
@given(st.lists(_rows(), max_size=4))
def test_the_table_from_columns_is_the_table_row_by_row(episodes):
    named = [(f"ep{j:02d}", rows) for j, rows in reversed(list(enumerate(episodes)))]
    parts = [StateColumns.of_rows(eid, "train", rows) for eid, rows in named]
    assert states_table(parts).equals(_row_by_row(named))
    for (_, rows), p in zip(named, parts, strict=True):
        assert p.rows() == tuple(rows)
        again = StateColumns.from_json(orjson.loads(orjson.dumps(p.to_json())))  # a thor run's part
        assert again.rows() == tuple(rows)


def test_no_states_make_an_empty_table_of_the_schema():
    assert states_table([]).schema == STATES_SCHEMA and states_table([]).num_rows == 0


def _assert_state_rules(rep) -> None:
    """Each state's ids sorted and unique, its types those of its ids, near a superset of seen."""
    for s in rep.states:
        assert list(s.visible_object_ids) == sorted(set(s.visible_object_ids))
        assert list(s.near_object_ids) == sorted(set(s.near_object_ids))
        assert s.visible_types == tuple(sorted({object_type(i) for i in s.visible_object_ids}))
        assert set(s.visible_object_ids) <= set(s.near_object_ids)
    by_row = _row_by_row([(rep.episode_id, list(rep.states))], rep.split)
    assert states_table([states_columns(rep)]).equals(by_row)


def test_the_geometry_columns_keep_the_rules_of_a_state_and_its_held_object():
    apple = "Apple|+01.00|+00.90|+00.20"
    lows = [low("RotateRight", 0), low("PickupObject", 0, KNIFE), low("SliceObject", 0, apple),
            low("PutObject", 0, KNIFE, COUNTER), low("PickupObject", 0, f"{apple}|AppleSliced_2"),
            low("RotateLeft", 0), low("RotateLeft", 0)]
    poses = [{"objectName": "Apple_1", "position": {"x": 1.0, "y": 0.9, "z": 0.2}, "rotation": {"y": 0}},
             {"objectName": "Knife_2", "position": {"x": 1.0, "y": 0.91, "z": -0.2}, "rotation": {"y": 0}}]
    rep = replay_episode(episode(lows, poses=poses), LAYOUT)
    _assert_state_rules(rep)
    assert [KNIFE in s.visible_object_ids for s in rep.states[2:4]] == [True, True]  # held
    assert rep.states[-1].visible_object_ids == (f"{apple}|AppleSliced_2",)  # held, made by the slicing
    assert rep.columns is not None and len(rep.columns) == len(rep.states) == len(lows) + 1
    again = replay_episode(episode(fetch_apple()), LAYOUT)
    _assert_state_rules(again)
    seen = [APPLE in s.visible_object_ids for s in again.states]
    assert not seen[0] and seen[2:5] == [True] * 3  # in the closed fridge; then held from 2 to 4


@pytest.mark.alfred
def test_the_geometry_columns_keep_the_rules_on_real_episodes(alfred, tmp_path):
    run_replay(["valid_unseen"], tmp_path, alfred=alfred, backend="geometry", progress=False)
    rows = [r for r in read_episodes(tmp_path, "valid_unseen") if r.status == "ok"][:40]
    assert len(rows) == 40
    held = 0
    for r in rows:
        ep = Episode.from_json(r.episode)
        rep = replay_episode(ep, layout_of(alfred, r.scene))
        _assert_state_rules(rep)
        for la in ep.low_actions:  # what was picked up is seen in the next state, wherever the camera looks
            if la.action == "PickupObject":
                assert la.object_id in rep.states[la.idx + 1].visible_object_ids
                held += 1
    assert held >= 40


def test_a_part_of_the_older_layout_is_replayed_again_not_misread(tmp_path):
    from replay.run import _resumed

    header = {"replay_version": "1", "backend": "thor", "input_sha256": "abc"}
    rows = [StateRow(0, 0, "End", 0.0, 0.9, 0.0, 0.0, 30.0, (_IDS[0],), ("Apple",))]
    cols = StateColumns.of_rows("ep", "valid_seen", rows)
    part = tmp_path / "ep.json"
    part.write_bytes(orjson.dumps({**header, "result": ["ok", [["Apple"], cols.to_json(), {}]]}))
    status, (types, got, extra) = _resumed(part, header)
    assert (status, types, extra) == ("ok", ["Apple"], {}) and got.rows() == tuple(rows)
    older = {"episode_id": ["ep"], "split": ["valid_seen"], "state_idx": [0], "visible_object_ids": [_IDS[0]],
             "visible_object_ids_n": [1]}  # a state's lists as flat values and counts
    part.write_bytes(orjson.dumps({**header, "result": ["ok", [["Apple"], older, {}]]}))
    assert _resumed(part, header) is None
