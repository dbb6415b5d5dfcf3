"""qagen.release.holdout: words of a type, whole-word mentions, and the seeded held-out sets."""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.plumbing.fileio import read_json
from qagen.plumbing.releases import release_dirs
from qagen.plumbing.text import type_words
from qagen.release import holdout
from qagen.release.stats import ReleaseError

from ..release_synth import RELEASE_V1, row, write_release, write_rows


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    return write_release(tmp_path_factory.mktemp("h") / "r")


def test_type_words():
    assert "butter knife" in type_words("ButterKnife")
    assert "tv stand" in type_words("TVStand")
    assert {"keys", "keychain"} <= set(type_words("KeyChain"))
    assert "sliced apple" in type_words("AppleSliced")
    assert "cd" in type_words("CD")


@pytest.mark.parametrize(
    ("text", "words", "hit"),
    [
        ("Pick up the Keys off the table.", ["keys"], True),
        ("put two tomatoes in the fridge", ["tomato"], True),
        ("put the apples on the counter", ["apple"], True),
        ("type on the keyboard", ["key"], False),  # whole words only
        ("take the pencil", ["pen"], False),
        ("go to the tv stand, pick up the remote", ["tv stand"], True),
        ("go to the tv, then the stand", ["tv stand"], False),
        ("slice the butter-knife", ["butter knife"], True),
    ],
)
def test_summary_mentions(text, words, hit):
    assert holdout.summary_mentions(text, words) is hit


def _independent_mentions(release: Path, words: dict[str, list[str]]) -> dict[str, dict[str, set[str]]]:
    """Same rule, written with regexes over the raw shards (no shared code path)."""
    out: dict[str, dict[str, set[str]]] = {}
    for split in ("train", "valid_seen", "valid_unseen"):
        per = {t: set() for t in words}
        for p in sorted((release / split).glob("*.parquet")):
            for r in pq.read_table(p).to_pylist():
                if r["qtype"] not in ("long_summary", "short_summary"):
                    continue
                for t, ws in words.items():
                    pats = [r"\b" + r"\W+".join(map(re.escape, w.split())) + r"(s|es)?\b" for w in ws]
                    if any(re.search(pt, r["answer"], re.I) for pt in pats):
                        per[t].add(r["episode_id"])
        out[split] = per
    return out


def _task_objects(release: Path) -> set[str]:
    """The object and movable receptacle named by each QA split's task paths."""
    out: set[str] = set()
    for p in sorted(release.glob("*/*.parquet")):
        if p.parent.name == "ood":
            continue
        for tp in pq.read_table(p, columns=["task_path"]).column("task_path").to_pylist():
            _, obj, movable, _, _ = tp.split("/")[0].split("-")
            out |= {re.sub("(Sliced|Cracked)$", "", obj), movable} - {"None"}
    return out


def test_sets_follow_the_protocol(release):
    h = holdout.make_holdout(release, seed=0)
    assert h["version"] == 2 and h["seed"] == 0
    movable = _task_objects(release)
    assert h["movable"] == sorted(movable)
    types = sorted(
        {
            t
            for p in sorted(release.glob("*/*.parquet"))
            for o in pq.read_table(p, columns=["objects"]).column("objects").to_pylist()
            for t in o
            if not t.endswith(("Sliced", "Cracked"))
        }
    )
    assert set(types) - movable, "the fixture must have types no task moves"
    mentions = _independent_mentions(release, {t: type_words(t) for t in types})
    n = Counter({t: sum(len(mentions[s][t]) for s in mentions) for t in types if t in movable})
    ranked = sorted((t for t in n if n[t]), key=lambda t: (-n[t], t))
    assert h["top_excluded"] == ranked[:2]
    assert h["candidates"] == ranked[2:32] and len(h["candidates"]) == 30
    assert len(h["sets"]) == 3
    seen: set[str] = set()
    for i, s in enumerate(h["sets"]):
        assert s["id"] == i and len(s["types"]) == 5 and set(s["types"]) <= set(h["candidates"])
        assert seen.isdisjoint(s["types"])
        seen |= set(s["types"])
        assert set(s["words"]) == {w for t in s["types"] for w in type_words(t)}
        for split, eps in s["episodes"].items():
            assert eps == sorted(set().union(*(mentions[split][t] for t in s["types"])))
        assert sum(len(v) for v in s["episodes"].values()) > 0


def test_state_variants_are_not_candidates(tmp_path):
    rows = [
        row("train", f"e{k}", "object_yes_no", 0, "was there a sliced apple?", "yes", objects=["AppleSliced"])
        for k in range(3)
    ]
    rows += [row("train", "e0", "object_yes_no", 1, "was there an egg?", "no", objects=["EggCracked", "Egg"])]
    rel = write_rows(tmp_path / "r", {"train": rows})
    assert holdout._object_types(rel, ["train"], read_json(rel / "manifest.json")) == ["Egg"]


def test_receptacles_are_never_held_out(tmp_path):
    """A receptacle mentioned in every summary is no candidate; the movable types are, in rank order."""
    movable = [f"Thing{c}" for c in "ABCDEFGHIJKLMNOPQ"]  # 17 = 2 skipped + 15 for three sets of five
    rows = []
    for i, t in enumerate(movable):
        for k in range(len(movable) - i):  # ThingA in 17 episodes, ThingQ in 1: a strict ranking
            ep = f"e{i:02d}_{k:02d}"
            rows += [
                row("train", ep, "object_yes_no", 0, "q", "yes", objects=[t, "Sofa"], task=f"{t}-None-Sofa"),
                row("train", ep, "long_summary", 0, "narrate", f"go to the sofa, pick up the {_split(t)}",
                    task=f"{t}-None-Sofa"),
            ]
    rel = write_rows(tmp_path / "r", {"train": rows})
    h = holdout.make_holdout(rel, seed=0)
    assert "Sofa" not in h["movable"] and "Sofa" not in h["candidates"] + h["top_excluded"]
    assert h["top_excluded"] == movable[:2] and h["candidates"] == movable[2:]
    assert sorted(t for s in h["sets"] for t in s["types"]) == movable[2:]
    # an annotator's short summary alone makes an episode held out ("cup" said of a mug)
    cup = movable[2]
    rows.append(row("train", "mug_ep", "short_summary", 0, "q", f"chill the {_split(cup)}", task="Mug-X-Y"))
    h2 = holdout.make_holdout(write_rows(tmp_path / "r2", {"train": rows}), seed=0)
    held_with = next(s for s in h2["sets"] if cup in s["types"])
    assert "mug_ep" in held_with["episodes"]["train"]
    assert all("mug_ep" not in s["episodes"]["train"] for s in h2["sets"] if s is not held_with)
    bad = write_rows(tmp_path / "bad", {"train": [row("train", "e", "long_summary", 0, "q", "a", task="X")]})
    with pytest.raises(ReleaseError, match="task_path"):
        holdout.make_holdout(bad)


def _split(t: str) -> str:
    return re.sub(r"(?<=[a-z])(?=[A-Z])", " ", t).lower()


def test_seeded_and_deterministic(release):
    a, b = holdout.make_holdout(release, 0), holdout.make_holdout(release, 0)
    assert a == b
    others = [holdout.make_holdout(release, s)["sets"] for s in (1, 2, 3)]
    assert any(o != a["sets"] for o in others)
    assert all(holdout.make_holdout(release, s)["candidates"] == a["candidates"] for s in (1, 2))


def test_command_writes_holdout_json(release):
    res = CliRunner().invoke(app, ["holdout", str(release), "--seed", "0"])
    assert res.exit_code == 0, res.output
    assert read_json(release / "holdout.json") == holdout.make_holdout(release, 0)
    assert "set 0:" in res.output


def test_too_few_types_is_a_clean_error(tmp_path):
    rows = [row("train", f"e{k}", "long_summary", 0, "narrate", "pick up the apple") for k in range(3)]
    rows += [row("train", "e0", "object_yes_no", 0, "was there an apple?", "yes", objects=["Apple"])]
    rel = write_rows(tmp_path / "r", {"train": rows})
    with pytest.raises(ReleaseError, match="object types"):
        holdout.make_holdout(rel)
    res = CliRunner().invoke(app, ["holdout", str(rel)])
    assert res.exit_code == 1 and "Traceback" not in res.output


# the committed releases with a holdout, oldest first
HOLDOUT_RELEASES = [r for r in release_dirs(RELEASE_V1.parent) if (r / "holdout.json").exists()]


@pytest.mark.skipif(not HOLDOUT_RELEASES, reason="no committed release has a holdout.json")
def test_committed_holdout_is_current():
    # releases/v1 is frozen with a version-1 holdout (receptacles mixed in); the newest release
    # has the current version, and every release of that version is what make_holdout writes
    version = holdout.HOLDOUT_VERSION
    current = [r for r in HOLDOUT_RELEASES if read_json(r / "holdout.json")["version"] == version]
    assert HOLDOUT_RELEASES[-1] in current, f"{HOLDOUT_RELEASES[-1]}: holdout.json is not version {version}"
    for rel in current:
        committed = read_json(rel / "holdout.json")
        assert committed == holdout.make_holdout(rel, committed["seed"]), rel
        for s in committed["sets"]:
            assert len(s["types"]) == 5 and all(
                s["episodes"][sp] for sp in ("train", "valid_seen", "valid_unseen")
            )


@pytest.mark.skipif(not (RELEASE_V1 / "manifest.json").exists(), reason="releases/v1 not built")
def test_release_v1_sets_are_movable_objects():
    h = holdout.make_holdout(RELEASE_V1, 0)
    held = [t for s in h["sets"] for t in s["types"]]
    assert len(set(held)) == 15 and set(held) <= set(h["movable"])
    # the receptacles the version-1 sets held out, and ALFRED's big ones, are never candidates
    receptacles = ("BathtubBasin", "Sofa", "Shelf", "Dresser", "Toilet", "CounterTop", "Cabinet", "Drawer")
    for receptacle in receptacles:
        assert receptacle not in h["movable"] and receptacle not in h["candidates"]
    assert {"Apple", "Mug", "KeyChain", "Bowl"} <= set(h["candidates"])
    assert h["top_excluded"] == ["Knife", "ButterKnife"]
    for s in h["sets"]:
        assert all(len(s["episodes"][sp]) >= 10 for sp in ("train", "valid_seen", "valid_unseen"))
