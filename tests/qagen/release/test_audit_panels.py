"""qagen.release.audit_metadata and audit_memory: each rule finds a leak planted in a column, a
random column stays near chance, and memory of what a scene holds answers object questions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from qagen.release.audit_memory import Memory, TypeWords, fit_memory, score_memory
from qagen.release.audit_metadata import metadata_panel
from qagen.release.audit_panels import verdicts


def _frame(n: int, seed: int, split: str) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    answers = rng.choice(["yes", "no"], size=n)
    eps = [f"{split}_e{i // 4}" for i in range(n)]
    return pd.DataFrame({
        "question_id": [f"{e}/object_yes_no/{i % 4:02d}" for i, e in enumerate(eps)],
        "split": split,
        "episode_id": eps,
        "qtype": "object_yes_no",
        "question": rng.choice(["did you see a cup?", "did you see a mug?"], size=n),
        "answer": answers,
        "choices": [[] for _ in range(n)],
        # planted: evidence only for a "yes"; high_idx random
        "evidence_states": [[1, 2] if a == "yes" else [] for a in answers],
        "high_idx": rng.integers(-1, 3, size=n).astype(int),
    })


def test_a_column_equal_to_the_answer_scores_one_and_a_random_one_near_chance():
    train, ev = _frame(2000, 0, "train"), _frame(1000, 1, "valid_seen")
    panel = metadata_panel("yes_no", train, ev, "no")
    assert panel["evidence_states"]["best"] == 1.0 and not panel["evidence_states"]["allowed"]
    assert abs(panel["high_idx"]["best"] - 0.5) < 0.06
    assert panel["question_index"]["allowed"] and panel["question_index"]["best"] < 0.56


def test_an_allowed_column_that_leaks_fails_its_verdict():
    train, ev = _frame(2000, 0, "train"), _frame(1000, 1, "valid_seen")
    for df in (train, ev):  # the index numbers yes before no: k tells the answer
        df["question_id"] = [f"{e}/object_yes_no/{0 if a == 'yes' else 1:02d}"
                             for e, a in zip(df["episode_id"], df["answer"], strict=True)]
    panel = metadata_panel("yes_no", train, ev, "no")
    assert panel["question_index"]["best"] == 1.0
    got = verdicts("object_yes_no", "yes_no", 0.5, "valid_seen", {}, {"metadata": panel}, True)
    bad = {v["baseline"] for v in got if v["must_hold"] and not v["ok"]}
    assert bad == {"question_index"}
    assert any(v["baseline"] == "evidence_states" and not v["must_hold"] for v in got)


def _scene_rows(scenes, types, answers, split):
    return pd.DataFrame({
        "episode_id": [f"{split}{i}" for i in range(len(scenes))],
        "scene": scenes, "room": [int(s[9:]) // 100 for s in scenes],
        "question": [f"did you see a {t}?" for t in types], "answer": answers,
        "choices": [[] for _ in scenes],
    })


def test_scene_memory_answers_what_a_scene_always_holds_and_room_memory_does_not():
    # FloorPlan1 always shows a mug, FloorPlan2 never; both kitchens: the room cannot tell them apart
    seen = {f"a{i}": frozenset({"Mug"}) for i in range(10)} | {f"b{i}": frozenset({"Cup"}) for i in range(10)}
    scene_of = {e: "FloorPlan1" if e[0] == "a" else "FloorPlan2" for e in seen}
    memory = Memory(seen, scene_of, {"FloorPlan1": 0, "FloorPlan2": 0})
    words = TypeWords(memory.types)
    scenes = ["FloorPlan1", "FloorPlan2"] * 50
    train = _scene_rows(scenes, ["mug"] * 100, ["yes", "no"] * 50, "t")
    ev = _scene_rows(scenes, ["mug"] * 100, ["yes", "no"] * 50, "v")
    acc = score_memory("object_yes_no", fit_memory("yes_no", train, memory, words), ev)
    assert acc["scene_share"] == 1.0 and acc["scene_type_majority"] == 1.0
    assert acc["room_share"] == 0.5


V6 = Path(__file__).resolve().parents[3] / "releases" / "v6"


@pytest.mark.slow
@pytest.mark.skipif(not (V6 / "manifest.json").is_file(), reason="releases/v6 not here")
def test_on_v6_the_panels_find_the_known_leaks_and_the_rebuilt_subset_has_none():
    from qagen.release.audit_rows import load_rows
    from qagen.release.stats import read_manifest
    from qagen.release.subset import scene_balanced

    manifest = read_manifest(V6)
    train, ev = load_rows(V6, "train", manifest), load_rows(V6, "valid_seen", manifest)
    q = "object_yes_no"
    tr, rows = train[train["qtype"] == q], ev[ev["qtype"] == q]
    panel = metadata_panel("yes_no", tr, rows, "no")
    assert panel["evidence_states"]["best"] == 1.0  # evidence only for a "yes"
    assert panel["split"]["best"] == 0.5 and panel["episode_id"]["best"] == 0.5
    from qagen.release.audit_panels import Panels

    panels = Panels(V6, manifest, train, "train")
    memory = panels.score(q, "yes_no", panels.fit(q, "yes_no", tr), rows, "valid_seen", "no")["memory"]
    assert memory["scene_share"] > 0.7 and memory["room_share"] <= 0.55
    s = scene_balanced(V6)
    assert sum(e["rows"] for e in s["qtypes"].values()) >= 500
    for e in s["qtypes"].values():
        assert e["memory_best"] <= 0.5 and e["best"] <= 0.5


def test_a_majority_is_the_most_frequent_label_ties_to_the_first_in_string_order():
    from qagen.release.audit_metadata import majority, words

    keys = ["a", "a", "a", "b", "b", "c", None, None, ("x", 1), ("x", 1)]
    labels = np.array(["no", "yes", "no", "yes", "no", "yes", "yes", "yes", "second", "first"], dtype=object)
    assert majority(keys, labels) == {"a": "no", "b": "no", "c": "yes", ("x", 1): "first"}
    # a key with fewer train rows than the support answers nothing (the caller's fallback)
    assert majority(keys, labels, support=3) == {"a": "no"}
    assert majority([float("nan"), 1.0], np.array(["yes", "no"], dtype=object)) == {1.0: "no"}
    assert words("BathtubBasin in the sink_basin") == frozenset({"bathtub", "basin", "sink"})


def test_state_words_are_the_words_of_each_states_types_action_and_targets():
    import pyarrow as pa

    from qagen.release.audit_metadata import state_words_of, words

    states = pa.table({
        "episode_id": ["e1", "e1", "e1", "e2"],
        "state_idx": pa.array([0, 1, 2, 0], pa.int32()),
        "seen_types": [["SinkBasin", "Apple"], [], None, ["Apple", "SinkBasin"]],
        "action": ["PickupObject", None, "PutObject", "PickupObject"],
        "action_targets": [["Apple"], None, [], ["Apple"]],
    })
    get = state_words_of(states)
    assert get("e1", (0,)) == words("SinkBasin Apple PickupObject Apple") == get("e2", (0,))
    assert get("e1", (1,)) == words("nan")  # a missing action, as pandas read it
    assert get("e1", (1, 2)) == words("nan PutObject")
    assert get("e1", (7,)) == get("e3", (0,)) == frozenset()


def _counted(keys: list, labels: list, support: int) -> dict:
    """The majority rule as a count per (key, label) states it: the reference the coded one must match."""
    n: dict = {}
    for k, a in zip(keys, labels, strict=True):
        n[(k, a)] = n.get((k, a), 0) + 1
    total: dict = {}
    for (k, _), c in n.items():
        total[k] = total.get(k, 0) + c
    best: dict = {}
    for (k, a), c in n.items():
        if total[k] >= support and k is not None and not (isinstance(k, float) and k != k):
            had = best.get(k)
            if had is None or c > had[0] or (c == had[0] and str(a) < str(had[1])):
                best[k] = (c, a)
    return {k: a for k, (_, a) in best.items()}


@pytest.mark.parametrize("seed", range(6))
def test_coded_baselines_answer_as_the_counted_majority_of_each_key_and_question(seed):
    from qagen.release.audit_metadata import _codes, _codes_in, _fit_rule, _Labels, _predict

    rng = np.random.default_rng(seed)
    pool = [None, 0, 1, 2, True, "a", "b", ("x", 1), ("x", None), (), 7.5, "z"]
    questions = ["q1", "q2", "q3", None, "q4"]

    def draw(n, m):  # the eval rows have a key (z) and a question (q4) train never had
        return [pool[i] for i in rng.integers(0, m + 7, n)], [questions[i] for i in rng.integers(0, m, n)]

    keys, train_q = draw(300, 4)
    ev_keys, rows_q = draw(120, 5)
    labels = np.array(rng.choice(["yes", "no", "maybe"], size=300), dtype=object)
    q_codes, q_values, _ = _codes(train_q)
    fit = {"labels": _Labels(labels), "q_codes": q_codes, "width": len(q_values) + 1}
    values = np.append(fit["labels"].values, np.array(["prior"], dtype=object))
    for support in (1, 3, 40):
        rule = _fit_rule(keys, fit, support)
        pred, pred_q = _predict(rule, ev_keys, _codes_in(q_values, rows_q), fit["width"], values, "prior")
        alone = _counted(keys, labels.tolist(), support)
        # a (key, question) pair is a key even where its key is None
        with_q = _counted(list(zip(keys, train_q, strict=True)), labels.tolist(), support)
        want = [alone.get(k, "prior") for k in ev_keys]
        assert pred.tolist() == want
        pairs = zip(ev_keys, rows_q, strict=True)
        assert pred_q.tolist() == [with_q.get(kq, p) for kq, p in zip(pairs, want, strict=True)]
