"""The cache backend: replays thor dumps, and names the file and field of a bad one."""

from __future__ import annotations

import orjson
import pytest
import zstandard

from replay.base import BackendUnavailable, ReplayError
from replay.cache import CacheBackend, dump_path, read_dump, replay_from_dump
from replay.thor import ThorBackend
from tests.replay.thor_fakes import APPLE_SLICE, FRIDGE, TABLE, VISIBLE, FakeController, make_episode


@pytest.fixture
def cache(tmp_path):
    """A cache folder holding the thor dump of the fixture episode."""
    ThorBackend(controller=FakeController(VISIBLE), dump_dir=tmp_path).replay(make_episode(), None)
    return tmp_path


def _rewrite(cache, ep, edit):
    path = dump_path(cache, ep.split, ep.episode_id)
    d = read_dump(path)
    edit(d)
    path.write_bytes(zstandard.ZstdCompressor().compress(orjson.dumps(d)))
    return path


def test_replays_a_dump(cache):
    ep = make_episode()
    r = CacheBackend(cache).replay(ep, None)
    assert r.backend == "cache" and r.episode_id == ep.episode_id and len(r.states) == 9
    assert r.states[5].visible_object_ids == (APPLE_SLICE, TABLE, FRIDGE)
    assert r.object_types == ("Apple", "DeskLamp", "DiningTable", "Fridge", "Knife")


def test_missing_cache_dir_is_unavailable(tmp_path):
    with pytest.raises(BackendUnavailable, match="does not exist"):
        CacheBackend(tmp_path / "nope")
    assert not CacheBackend.available()[0]


def test_episode_missing_from_cache(cache):
    ep = make_episode(task_id="trial_T20200101_000000_000002")
    with pytest.raises(ReplayError, match=r"trial_T20200101_000000_000002\.json\.zst: not in the cache"):
        CacheBackend(cache).replay(ep, None)
    # same trial, other split: another file
    with pytest.raises(ReplayError, match=r"valid_unseen/.*not in the cache"):
        CacheBackend(cache).replay(make_episode(split="valid_unseen"), None)


def test_other_task_id(cache):
    ep = make_episode()
    path = _rewrite(cache, ep, lambda d: d.update(episode_id="trial_T19990101_000000_000000"))
    with pytest.raises(ReplayError) as e:
        CacheBackend(cache).replay(ep, None)
    assert str(e.value).startswith(f"{path}: episode_id: is 'trial_T19990101_000000_000000'")


def test_wrong_number_of_states(cache):
    ep = make_episode()
    path = _rewrite(cache, ep, lambda d: d["states"].pop())
    with pytest.raises(ReplayError) as e:
        CacheBackend(cache).replay(ep, None)
    assert str(e.value) == f"{path}: states: has 8 states, the episode has 8 low actions (needs 9)"


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d.update(format="other"), "format"),
        (lambda d: d.update(version=99), "version"),
        (lambda d: d.update(scene="FloorPlan8"), "scene"),
        (lambda d: d["states"][3].update(action="MoveAhead"), "states[3].action"),
        (lambda d: d["states"][2]["agent"].update(x="far"), "states[2].agent.x"),
        (lambda d: d["states"][2]["agent"].pop("horizon"), "states[2].agent.horizon"),
        (lambda d: d["states"][4]["visible"].append("Ghost|+00.00|+00.00|+00.00"), "states[4].visible"),
        (lambda d: d["states"][1]["visible"].reverse(), "states[1].visible"),
        (lambda d: d["states"][6].update(removed=["Ghost|+00.00|+00.00|+00.00"]), "states[6].removed"),
        (lambda d: d["states"][0]["objects"][0].pop("objectType"), "states[0].objects[0].objectType"),
        (lambda d: d["states"][0].pop("objects"), "states[0].objects"),
    ],
)
def test_inconsistent_dump_names_file_and_field(cache, edit, field):
    ep = make_episode()
    path = _rewrite(cache, ep, edit)
    with pytest.raises(ReplayError) as e:
        CacheBackend(cache).replay(ep, None)
    assert str(e.value).startswith(f"{path}: {field}: ")


def test_not_a_dump(cache):
    ep = make_episode()
    path = dump_path(cache, ep.split, ep.episode_id)
    path.write_bytes(b"\x80\x04 this is a pickle, not a dump")
    with pytest.raises(ReplayError, match=r"json\.zst: <file>: not a zstd-compressed JSON dump"):
        CacheBackend(cache).replay(ep, None)
    path.write_bytes(zstandard.ZstdCompressor().compress(b"[1, 2]"))
    with pytest.raises(ReplayError, match="<file>: top level is not an object"):
        CacheBackend(cache).replay(ep, None)


def test_ids_cannot_escape_the_cache(tmp_path):
    with pytest.raises(ReplayError, match="episode_id '../x' cannot name a cache file"):
        dump_path(tmp_path, "valid_seen", "../x")
    with pytest.raises(ReplayError, match="split"):
        dump_path(tmp_path, "..", "trial_T1")


def test_replay_from_dump_is_the_shared_builder(cache):
    ep = make_episode()
    d = read_dump(dump_path(cache, ep.split, ep.episode_id))
    assert replay_from_dump(d, ep, "x").states == CacheBackend(cache).replay(ep, None).states
