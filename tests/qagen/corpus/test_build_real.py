"""Real ALFRED episodes, some corrupted at test time: the bad ones are listed, the rest build."""

from __future__ import annotations

import orjson
import pyarrow as pa
import pytest

from qagen.corpus.build import build, load_split
from qagen.corpus.prior_fit import compute_priors
from qagen.plumbing.fileio import write_json, write_parquet
from qagen.release.validate import validate
from qagen.sources.ingest import ingest, read_episodes

from ..shard_edit import split_table

pytestmark = pytest.mark.alfred


def _damage(kind: str, data: bytes) -> bytes:
    if kind == "truncated":
        return data[: len(data) // 2]
    if kind == "non_utf8":
        return data.replace(b'"task_type"', b'"task_\xff\xfetype"', 1)
    d = orjson.loads(data)
    if kind == "no_plan":
        del d["plan"]
    elif kind == "wrong_type":
        d["plan"]["high_pddl"][0]["discrete_action"]["args"] = 5
    elif kind == "bad_arity":
        put = next(h for h in d["plan"]["high_pddl"] if h["discrete_action"]["action"] == "GotoLocation")
        put["discrete_action"]["args"] = ["fridge", "cabinet"]
    elif kind == "short_annotation":
        d["turk_annotations"]["anns"][0]["high_descs"].pop()
    return orjson.dumps(d)


KINDS = ["truncated", "non_utf8", "no_plan", "wrong_type", "bad_arity", "short_annotation"]


def _fake_replay(work, split):
    """States/scenes tables for the ingested episodes (what they saw: what they touched)."""
    states, scenes = [], []
    for r in read_episodes(work, split):
        if r.status != "ok":
            continue
        ep = r.load()
        ids = [i for a in ep.low_actions for i in (a.object_id, a.receptacle_object_id) if i]
        touched = sorted({i.split("|")[0] for i in ids})
        # one state per low action, then the final one, as the replay numbers them
        lows = ep.low_actions
        for k in range(len(lows) + 1):
            a = lows[min(k, len(lows) - 1)]
            states.append({"episode_id": ep.episode_id, "split": split, "state_idx": k,
                           "high_idx": a.high_idx, "action": a.action if k < len(lows) else "End",
                           "x": 0.0, "y": 0.0, "z": 0.0, "rotation": 0.0, "horizon": 0.0,
                           "visible_object_ids": [], "visible_types": touched})
        scenes.append({"episode_id": ep.episode_id, "split": split, "task_path": r.task_path,
                       "scene": ep.scene, "object_types": touched + ["CounterTop"], "backend": "test",
                       "status": "ok", "reason": ""})
    write_parquet(work / "states" / f"{split}.parquet", pa.Table.from_pylist(states))
    write_parquet(work / "scenes" / f"{split}.parquet", pa.Table.from_pylist(scenes))
    write_json(work / "states" / f"{split}.json", {"replay_version": "test", "backend": "test"})


def test_corrupted_copies_are_listed_and_the_rest_builds(alfred, tmp_path):
    tree = tmp_path / "alfred"
    raws = []
    for raw in alfred.iter_split("valid_seen"):
        raws.append(raw)
        if len(raws) == 14:
            break
    damaged = {}
    for i, raw in enumerate(raws):
        kind = KINDS[i] if i < len(KINDS) else None
        p = tree / "data/json_2.1.0/valid_seen" / raw.task_path / "traj_data.json"
        p.parent.mkdir(parents=True)
        p.write_bytes(_damage(kind, raw.data) if kind else raw.data)
        if kind:
            damaged[raw.task_path] = kind
    work = tmp_path / "replay"
    ingest(tree, ["valid_seen"], work, progress=False)
    _fake_replay(work, "valid_seen")
    se = load_split(work, "valid_seen")
    pri = compute_priors([f for _, _, f in se.usable], {e.episode_id: v for e, v, _ in se.usable})
    pri.save(tmp_path / "priors.json")

    m = build(work, tmp_path / "out", alfred=tree, splits=["valid_seen"], priors=tmp_path / "priors.json",
              progress=False)
    reasons = {e["task_path"]: e["reason"] for e in m["excluded"]}
    bad = {tp for tp, k in damaged.items() if k != "short_annotation"}
    assert set(reasons) == bad
    by_kind = {damaged[tp]: r for tp, r in reasons.items()}
    assert "invalid JSON" in by_kind["truncated"]
    assert "UTF-8" in by_kind["non_utf8"]
    assert by_kind["no_plan"].startswith("ingest: plan")
    assert "discrete_action.args" in by_kind["wrong_type"]
    assert by_kind["bad_arity"].startswith("generate: plan.high_pddl[")
    assert m["splits"]["valid_seen"]["episodes"] == len(raws) - len(bad)

    short = next(tp for tp, k in damaged.items() if k == "short_annotation")
    rows = split_table(tmp_path / "out", "valid_seen").to_pylist()
    mine = [r for r in rows if r["task_path"] == short]
    assert mine, "an episode with one short annotation still builds"
    aligned = {r["annotation_idx"] for r in mine if r["qtype"].startswith("complex")}
    assert 0 not in aligned and aligned  # the short annotation is not used for step-aligned questions
    report = validate(tmp_path / "out", alfred=tree, replay=work)
    assert report.ok, report.text()
