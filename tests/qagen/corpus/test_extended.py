"""The extended config on the real valid splits: built from the replay folder with the newest
release's priors, balanced per split as its types promise, every answer re-derived by
``validate --replay``, a corrupted row of every type caught (and a row's evidence states); and the
nine types untouched."""

from __future__ import annotations

import os
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from qagen.corpus.extended import NAMES, TYPES, known
from qagen.corpus.extended.base import Unit, select
from qagen.corpus.extended.order import shape, text_implied
from qagen.corpus.qtypes import TABLE
from qagen.corpus.questions import QA
from qagen.plumbing.fileio import read_json
from qagen.plumbing.qtypes import SPECS
from qagen.plumbing.releases import RULES_FILE, release_dirs
from qagen.plumbing.rooms import room_type
from qagen.release.stats import read_split
from qagen.release.validate import Report, validate

from ..shard_edit import read_rows, reseal, write_rows

ROOT = Path(__file__).parents[3]
# The replay of the valid splits (`replay --splits valid_seen,valid_unseen --out build/replay`).
REPLAY = Path(os.environ.get("QAGEN_REPLAY", ROOT / "build" / "replay"))
RELEASES = release_dirs(ROOT / "releases")
SPLITS = ("valid_seen", "valid_unseen")


def test_select_keeps_one_unit_of_every_class_per_key_within_the_cap():
    def u(key, a, n=1):
        return Unit(key, a, tuple(QA("t", f"{key} {a} {i}", a) for i in range(n)))

    units = [(0, u("k", "yes")), (1, u("k", "yes")), (2, u("k", "no")), (3, u("j", "yes")),
             (4, u("m", "no", 2)), (4, u("m", "yes", 2)), (5, u("m", "no", 2))]
    kept = select(units, ("yes", "no"), 3, np.random.default_rng(0))
    answers = Counter(q.answer for _, q in kept)
    assert answers["yes"] == answers["no"]
    assert not any(q.question.startswith("j ") for _, q in kept)  # a key with one class only: none
    per_episode = Counter(e for e, _ in kept)
    assert max(per_episode.values()) <= 3
    # episode 4's "yes" (2 rows) and "no" (2 rows) together pass its cap of 3: never kept as one group
    assert not (per_episode[4] == 4)
    for seed in range(20):  # key k always keeps one group: episode 2's "no" and one of the "yes"
        kept = select(units, ("yes", "no"), 3, np.random.default_rng(seed))
        assert sum(q.question.startswith("k ") for _, q in kept) == 2
    # open answers: each key's own answers are its classes, as many rows of each (key j, one
    # answer only, keeps none; key k one "yes" and one "no"; key m one group of each within the cap)
    for seed in range(20):
        kept = select(units, None, 2, np.random.default_rng(seed))
        by = Counter((q.question.split()[0], q.answer) for _, q in kept)
        assert len(kept) > 0 and not any(k == "j" for k, _ in by)
        for key in {k for k, _ in by}:
            assert by[(key, "yes")] == by[(key, "no")], (seed, by)


def test_order_shape_and_text_implied_pairs():
    assert shape("pick up the apple", "put the apple in the fridge") == ("pick up", "put", True)
    assert shape("go to the sink", "pick up the apple") == ("go to", "pick up", False)
    assert text_implied("pick up the apple", "put the apple in the fridge")
    assert not text_implied("go to the fridge", "put the apple in the fridge")


@pytest.fixture(scope="module")
def replay_dir(tmp_path_factory, alfred) -> Path:
    """``build/replay`` (or ``QAGEN_REPLAY``) where it has the valid splits, else a geometry replay
    of them made here from the real ALFRED data (a clean clone has no replay)."""
    if all((REPLAY / "states" / f"{split}.parquet").exists() for split in SPLITS):
        return REPLAY
    from replay import run_replay

    out = tmp_path_factory.mktemp("replay")
    run_replay(list(SPLITS), out, alfred=alfred, backend="geometry", progress=False)
    return out


@pytest.fixture(scope="module")
def built(tmp_path_factory, replay_dir, alfred):
    if not RELEASES:
        pytest.skip("no release for priors")
    from qagen.corpus.extended.build import build_extended

    out = tmp_path_factory.mktemp("extended")
    m = build_extended(replay_dir, out, priors=RELEASES[-1] / "priors.json", splits=SPLITS, source=alfred)
    return out / "extended", m


def test_the_episodes_config_names_alfreds_frame_of_every_state(built):
    """Given ALFRED, the extended build's episodes config names each state's frame, as the nine's."""
    folder, m = built
    assert m["episode_shards"]
    for sh in m["episode_shards"]:
        frames = pq.read_table(folder / sh["path"], columns=["frame"]).column("frame")
        assert frames.null_count == 0 and len(frames) == sh["rows"] > 0, sh["path"]


def test_every_type_asks_and_keeps_its_balance(built):
    folder, m = built
    assert m["config"] == "extended"
    for split in SPLITS:
        t = read_split(folder, split).to_pylist()
        by = defaultdict(list)
        for r in t:
            by[r["qtype"]].append(r)
        assert set(by) == set(NAMES), split
        for q in ("order_yes_no", "object_state_yes_no", "seen_by"):
            total = Counter(r["answer"] for r in by[q])
            assert total["yes"] == total["no"], (split, q)
        # order yes/no: every pair asked both ways in its episode, one yes and one no
        pairs = Counter((r["episode_id"], r["answer"]) for r in by["order_yes_no"])
        assert all(pairs[(e, "yes")] == pairs[(e, "no")] for e, _ in pairs)
        eo = by["order_either_or"]
        assert sum(r["answer"] == r["choices"][0] for r in eo) * 2 == len(eo)
        # counting: per (room type, object type) each of 0..3 as often as the others
        groups = defaultdict(Counter)
        for r in by["count"]:
            groups[(room_type(r["scene"]), r["objects"][0])][r["answer"]] += 1
        assert groups
        assert all(set(c) == {"0", "1", "2", "3"} and len(set(c.values())) == 1 for c in groups.values())
        # within a (room type, question) as many yes as no, and either/or's first option as often
        # right as wrong: neither the text nor the room type tells an answer
        for q in ("order_yes_no", "object_state_yes_no", "seen_by"):
            per = defaultdict(Counter)
            for r in by[q]:
                per[(room_type(r["scene"]), r["question"])][r["answer"]] += 1
            assert all(c["yes"] == c["no"] for c in per.values()), (split, q)
        per = defaultdict(Counter)
        for r in eo:
            per[(room_type(r["scene"]), r["question"])][r["answer"] == r["choices"][0]] += 1
        assert all(c[True] == c[False] for c in per.values()), split
        # seen_by: balanced within each scene too, so what a scene holds tells no answer
        per = defaultdict(Counter)
        for r in by["seen_by"]:
            per[(r["scene"], r["question"])][r["answer"]] += 1
        assert per and all(c["yes"] == c["no"] for c in per.values()), split
    assert not set(NAMES) & (set(TABLE) | set(SPECS))  # known only while a reader of the folder runs


def test_validate_rederives_every_row_and_catches_a_corrupted_one(built, replay_dir):
    folder, m = built
    report = validate(folder, replay=replay_dir)
    assert report.ok, report.text()
    # held to its own types' caps: the build's rules record names them
    own = read_json(folder / RULES_FILE)["own_caps"]
    want = {t.name: t.record.spec.most for t in TYPES if t.record.spec.most}
    assert want == {q: own[q] for q in NAMES if q in own}
    assert report.checked["rederived_rows"] == report.checked["rows"] == sum(
        m["splits"][s]["rows"] for s in SPLITS)

    from qagen.corpus.priors import Priors
    from qagen.release.rederive import rederive

    table = read_split(folder, "valid_seen")
    rows = table.to_pylist()
    wrong = {"yes": "no", "no": "yes", "0": "1", "1": "2", "2": "3", "3": "0"}
    bad_ids = {}
    for q in NAMES:
        r = next(r for r in rows if r["qtype"] == q)
        if q == "order_either_or":
            r["answer"] = r["choices"][1] if r["answer"] == r["choices"][0] else r["choices"][0]
        elif q == "take_out":
            r["answer"] = "a spoon" if r["answer"] != "a spoon" else "a fork"
        else:
            r["answer"] = wrong[r["answer"]]
        bad_ids[q] = r["question_id"]
    # a row whose answer is still right: the check reports one problem a row, the answer's first
    r = next(r for r in rows if r["qtype"] == "seen_by" and len(r["evidence_states"]) > 1
             and r["question_id"] not in bad_ids.values())
    r["evidence_states"] = r["evidence_states"][:-1]  # one state that supports the answer left out
    bad_evidence = r["question_id"]
    from qagen.release import rederive as rederive_module

    reports = []
    for workers, chunk in ((1, rederive_module.CHUNK), (2, rederive_module.CHUNK), (3, 7)):
        bad = Report(str(folder))
        with known(), pytest.MonkeyPatch.context() as mp:
            mp.setattr(rederive_module, "CHUNK", chunk)  # borders inside every episode's rows
            rederive(pa.Table.from_pylist(rows, schema=table.schema), m, bad, replay=replay_dir,
                     priors=Priors.load(folder / "priors.json"), workers=workers)
        reports.append(bad.to_json())
    # the same problems in the same order for any number of workers and any chunking
    assert reports[0] == reports[1] == reports[2]
    for q, qid in bad_ids.items():
        assert any(p.startswith(qid) and "answer should be" in p for p in bad.problems), q
    assert any(p.startswith(bad_evidence) and "evidence_states" in p for p in bad.problems)
    assert len(bad.problems) == len(NAMES) + 1


@pytest.mark.parametrize(("workers", "chunk"), [(1, 256), (3, 256), (2, 7)])
def test_workers_do_not_change_a_byte(built, replay_dir, alfred, tmp_path, monkeypatch, workers, chunk):
    from qagen.corpus.extended import build as extended_build
    from qagen.corpus.extended.build import build_extended

    # chunk borders of 7 episodes: each split is balanced over every chunk's sketches and candidates
    monkeypatch.setattr(extended_build, "CHUNK", chunk)

    build_extended(replay_dir, tmp_path, priors=RELEASES[-1] / "priors.json", splits=SPLITS, source=alfred,
                   workers=workers)

    def files(root):
        return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}

    assert len(files(built[0])) > 5
    assert files(tmp_path / "extended") == files(built[0])


def test_rebuilding_a_split_gives_the_same_rows(built, replay_dir):
    from qagen.corpus.extended.build import split_rows
    from qagen.corpus.priors import Priors

    folder, _ = built
    with known():
        table, _, _ = split_rows(replay_dir, "valid_unseen", Priors.load(folder / "priors.json"), seed=0)
    assert table.equals(read_split(folder, "valid_unseen").select(table.column_names).cast(table.schema))
    assert len(TYPES) == len(NAMES) == 6


def test_cli_builds_the_extended_config_and_validate_checks_it(tmp_path):
    """``qagen build --config extended`` on the hand-made replay, then ``validate --replay``."""
    import orjson
    from typer.testing import CliRunner

    from qagen.cli import app

    from ..qa_synth import write_replay

    if not RELEASES:
        pytest.skip("no release for priors")
    replay = write_replay(tmp_path / "replay")
    runner = CliRunner()
    args = ["build", "--config", "extended", "--replay", str(replay), "--out", str(tmp_path / "c"),
            "--no-ingest", "--no-progress", "-q"]
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "--priors" in r.output  # it draws from a release's priors
    r = runner.invoke(app, [*args, "--priors", str(RELEASES[-1] / "priors.json")])
    assert r.exit_code == 0, r.output
    assert "extended questions" in r.output and (tmp_path / "c" / "extended" / "manifest.json").is_file()
    assert not (tmp_path / "c" / "manifest.json").exists()  # the nine types' folder is not written
    r = runner.invoke(app, ["validate", str(tmp_path / "c" / "extended"), "--json", "--replay", str(replay)])
    assert r.exit_code == 0, r.output
    report = orjson.loads(r.stdout)
    assert report["ok"] is True and report["checked"]["rederived_rows"] == report["checked"]["rows"] > 0
    r = runner.invoke(app, ["build", "--config", "nine", "--replay", str(replay),
                            "--out", str(tmp_path / "d"), "--no-ingest"])
    assert r.exit_code == 2 and "unknown config" in r.output


def test_the_newest_release_carries_these_rows(built):
    """The valid splits built here (each split balanced on its own) are the newest release's
    extended shards, byte for byte, where it carries the config."""
    import hashlib

    from qagen.plumbing.releases import named_configs

    folder, m = built
    entry = named_configs(read_json(RELEASES[-1] / "manifest.json")).get("extended")
    if entry is None:
        pytest.skip(f"{RELEASES[-1].name} carries no extended config")
    committed = read_json(RELEASES[-1] / entry["path"])
    sha = {(s["split"], s["path"]): s["sha256"] for s in committed["shards"] + committed["episode_shards"]}
    assert m["shards"] and m["episode_shards"]
    for s in m["shards"] + m["episode_shards"]:
        assert sha[(s["split"], s["path"])] == s["sha256"] == hashlib.sha256(
            (folder / s["path"]).read_bytes()).hexdigest(), s["path"]


# Two rows releases/v6 carried that the raw trajectory contradicts: the only cup sits inside a
# microwave the robot never opened (0.12 m above its base, deep at its back), yet it was counted
# as seen; and a plate was "what you took out of the cabinet" after a glass bottle came out of it.
CONTRADICTED = {"valid_seen": "trial_T20190906_180021_201134/count/00",
                "valid_unseen": "trial_T20190908_015839_519239/take_out/00"}


def test_validate_rejects_the_rows_the_trajectory_contradicts(built, replay_dir, tmp_path):
    """Each of those rows put into the build in place of one of its type (so the counts the
    manifest records still hold) and the shard re-sealed as a careful tamperer would: the files
    agree with each other, and ``validate --replay`` flags exactly those two rows, each with why."""
    import shutil

    v6 = next((r for r in RELEASES if r.name == "v6"), None)
    if v6 is None:
        pytest.skip("releases/v6 is not here")
    folder, _ = built
    bad = tmp_path / "extended"
    shutil.copytree(folder, bad)
    m = read_json(bad / "manifest.json")
    for split, qid in CONTRADICTED.items():
        (payload,) = [r for r in pq.read_table(v6 / "extended" / split).to_pylist()
                      if r["question_id"] == qid]
        (sh,) = [s for s in m["shards"] if s["split"] == split]
        rows = read_rows(bad, sh["path"])
        per_episode = Counter(r["episode_id"] for r in rows)
        # the same id where the build has it, else a row of the type from an episode with others
        out = next((i for i, r in enumerate(rows) if r["question_id"] == qid), None)
        if out is None:
            out = next(i for i, r in enumerate(rows) if r["qtype"] == payload["qtype"]
                       and per_episode[r["episode_id"]] > 1 and r["episode_id"] != payload["episode_id"])
        rows[out] = {k: payload[k] for k in rows[out]}
        if payload["qtype"] == "count":
            # its evidence as this build's episode rows give it (the count's rule: the states where
            # the type is surely seen), or validate tells the row from the files alone
            ep = [e for e in pq.read_table(bad / "episodes" / split).to_pylist()
                  if e["episode_id"] == payload["episode_id"]]
            seen = [e["state_idx"] for e in ep if payload["objects"][0] in e["seen_types"]]
            rows[out]["evidence_states"] = seen
        rows.sort(key=lambda r: r["question_id"])
        write_rows(bad, rows, sh["path"])
    reseal(bad)
    assert validate(bad).ok, validate(bad).text()  # sealed: nothing in the files gives it away
    report = validate(bad, replay=replay_dir)
    assert report.n_problems == 2, report.text()
    count, take = (next(p for p in report.problems if p.startswith(CONTRADICTED[s] + ": "))
                   for s in ("valid_seen", "valid_unseen"))
    assert "answer should be 0" in count or "no sure count" in count, count
    assert "2 objects came out of the cabinet" in take and "Glassbottle|" in take, take


def test_take_out_counts_every_object_that_came_out_not_only_those_the_replay_saw():
    """A glass bottle taken out of the cabinet the replay already had in view (its containment was
    missed) still came out of it: "what did you take out of the cabinet?" has no one answer, so
    it is not asked. A knife picked up after walking away from an open fridge did not come out."""
    from types import SimpleNamespace as NS

    from qagen.corpus.extended.object_states import _one_answer, taken_out

    cab, fridge = "Cabinet|+01.00|+01.70|-02.00", "Fridge|+00.00|+00.00|+01.00"
    bottle, plate = "Glassbottle|+01.15|+01.67|-01.89", "Plate|+01.10|+01.67|-02.17"
    apple, knife = "Apple|+00.00|+00.90|+01.00", "Knife|+01.00|+00.91|-00.20"

    def la(idx, action, oid, high=0):
        return NS(idx=idx, action=action, object_id=oid, high_idx=high)

    lows = [la(10, "OpenObject", cab), la(11, "PickupObject", bottle, 1), la(12, "CloseObject", cab),
            la(20, "OpenObject", cab, 3), la(21, "PickupObject", plate, 3), la(22, "CloseObject", cab, 3),
            la(30, "OpenObject", fridge, 5), la(31, "PutObject", apple, 5), la(40, "PickupObject", knife, 6)]
    visible = [frozenset()] * 41
    visible[10] = visible[11] = frozenset({bottle})  # in view before the opening: the replay missed it
    visible[21] = frozenset({plate})
    visible[40] = frozenset({knife})
    got = taken_out(NS(low_actions=lows), NS(visible=visible))
    assert got["Cabinet"].objects == {bottle, plate} and got["Cabinet"].types == {"Plate"}
    assert _one_answer(got["Cabinet"]) is None  # the replay alone would have answered "a plate"
    assert got["Fridge"].objects == set()  # the knife came from the counter, the fridge open behind
    one = taken_out(NS(low_actions=lows[3:6]), NS(visible=visible))
    assert _one_answer(one["Cabinet"]) == "Plate" and one["Cabinet"].steps == {3}
