"""The generator's rules on hand-made episodes: balance, honesty, limits, determinism."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from qagen.corpus.generate import episode_rng, generate
from qagen.corpus.priors import Priors
from qagen.corpus.questions import type_phrase
from qagen.plumbing.schema import EITHER_OR_QTYPES, TEMPORAL_QTYPES, YES_NO_QTYPES

from ..qa_synth import fitted, write_replay


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    root = write_replay(tmp_path_factory.mktemp("replay"))
    splits, pri, pools = fitted(root)
    return root, splits, pri, pools


def _all(synth, max_per_type=10, seed=0):
    _, splits, pri, pools = synth
    out = []
    for s, se in splits.items():
        for ep, vis, facts in se.usable:
            rows = generate(ep, vis, episode_rng(seed, ep.episode_id), max_per_type, priors=pri,
                            pool=pools[s], facts=facts)
            out.append((ep, vis, facts, rows))
    return out


def test_yes_no_balanced_within_every_episode(synth):
    episodes, asked = _all(synth), Counter()
    assert episodes
    for _, _, _, rows in episodes:
        for q in YES_NO_QTYPES:
            c = Counter(r["answer"] for r in rows if r["qtype"] == q)
            assert c["yes"] == c["no"], (q, c)
            asked[q] += c["yes"]
    assert all(asked[q] > 0 for q in YES_NO_QTYPES), asked  # each type asked somewhere, not 0 == 0


def test_object_answers_true_and_either_or_has_exactly_one_seen(synth):
    checked = Counter()
    for _, vis, _, rows in _all(synth):
        for r in rows:
            checked[r["qtype"], r["answer"] if r["qtype"] == "object_yes_no" else ""] += 1
            if r["qtype"] == "object_yes_no":
                (t,) = r["objects"]
                assert (t in vis.seen) == (r["answer"] == "yes")
                if r["answer"] == "no":
                    assert t not in vis.maybe_seen  # surely unseen: not near, position known
            if r["qtype"] == "object_either_or":
                seen = [t for t in r["objects"] if t in vis.seen]
                assert len(seen) == 1 and r["answer"] == type_phrase(seen[0])
                assert r["answer"] in r["choices"] and len(set(r["choices"])) == 2
    assert min(checked["object_yes_no", "yes"], checked["object_yes_no", "no"],
               checked["object_either_or", ""]) > 0, checked


def test_action_negatives_never_done_even_at_low_level(synth):
    """A HeatObject step puts the object in the microwave: that may never be answered "no"."""
    heated = 0
    for _, _, facts, rows in _all(synth):
        plan = {s.text for s in facts.steps}
        if any(s.verb == "HeatObject" for s in facts.steps):
            heated += 1
            obj = next(s for s in facts.steps if s.verb == "HeatObject").args[0]
            assert f"put the {obj} in the microwave" in facts.done
        for r in rows:
            if r["qtype"] == "simple_action_yes_no":
                text = r["question"][len("did you "):-1]
                assert (text in plan) == (r["answer"] == "yes")
                assert r["answer"] == "yes" or text not in facts.done
            if r["qtype"] == "simple_action_either_or":
                other = [c for c in r["choices"] if c != r["answer"]][0]
                assert r["answer"] in plan and other not in facts.done
                assert other.split(" ")[0] == r["answer"].split(" ")[0]  # same verb
    assert heated


def test_complex_negatives_come_from_other_episodes_of_the_room_and_name_no_plan_step(synth):
    _, splits, _, pools = synth
    negatives = 0
    for ep, vis, facts, rows in _all(synth):
        for r in rows:
            if r["qtype"] == "complex_action_yes_no" and r["answer"] == "no":
                negatives += 1
                s = r["question"][len("did you "):-1]
                assert s not in facts.sentences
                assert not (pools[ep.split][vis.room].described[s] & facts.done)
                others = [f for _, v, f in splits[ep.split].usable
                          if f.episode.episode_id != ep.episode_id and v.room == vis.room]
                assert any(s in f.sentences for f in others)
    assert negatives > 0


def test_answers_are_simple_language_never_human_sentences(synth):
    step_answers = 0
    for _, _, facts, rows in _all(synth):
        texts = {s.text for s in facts.steps}
        for r in rows:
            if r["qtype"] in TEMPORAL_QTYPES or r["qtype"] == "simple_action_either_or":
                step_answers += 1
                assert r["answer"] in texts
            elif r["qtype"] in YES_NO_QTYPES:
                assert r["answer"] in ("yes", "no")
            assert r["answer"] not in facts.sentences or r["answer"] in texts
    assert step_answers > 0


def test_temporal_questions_name_only_unique_steps(synth):
    temporal = 0
    for _, _, facts, rows in _all(synth):
        counts = Counter(s.text for s in facts.steps)
        by_idx = {s.high_idx: j for j, s in enumerate(facts.steps)}
        for r in rows:
            if r["qtype"] in TEMPORAL_QTYPES:
                temporal += 1
                j = by_idx[r["high_idx"]]
                assert counts[facts.steps[j].text] == 1
                k = j - 1 if "before" in r["qtype"] else j + 1
                assert r["answer"] == facts.steps[k].text
    assert temporal > 0


def test_limits_and_no_repeats(synth):
    for max_per_type in (1, 3, 10):
        episodes = _all(synth, max_per_type)
        assert episodes and all(rows for *_, rows in episodes)  # max() of no counts would raise, not pass
        for _, _, _, rows in episodes:
            c = Counter(r["qtype"] for r in rows)
            assert max(c.values()) <= max_per_type
            pairs = [(r["question"], r["answer"]) for r in rows]
            assert len(pairs) == len(set(pairs))
            assert len({r["question_id"] for r in rows}) == len(rows)


def test_deterministic_and_independent_of_other_episodes(synth):
    _, splits, pri, pools = synth
    ep, vis, facts = splits["valid_seen"].usable[3]
    a = generate(ep, vis, episode_rng(0, ep.episode_id), 10, priors=pri, pool=pools["valid_seen"])
    # other episodes generated first, in another order: this one's output does not move
    for e2, v2, f2 in reversed(splits["valid_seen"].usable):
        generate(e2, v2, episode_rng(0, e2.episode_id), 10, priors=pri, pool=pools["valid_seen"], facts=f2)
    b = generate(ep, vis, episode_rng(0, ep.episode_id), 10, priors=pri, pool=pools["valid_seen"])
    assert a == b
    c = generate(ep, vis, episode_rng(1, ep.episode_id), 10, priors=pri, pool=pools["valid_seen"])
    assert c != a  # the run seed matters


def test_each_type_draws_from_its_own_stream(synth):
    """Asking fewer types (or changing one type's draws) leaves the other types' questions as
    they were: each type has its own stream, spawned in table order."""
    _, splits, pri, pools = synth
    actions = ("simple_action_yes_no", "complex_action_yes_no", "simple_action_either_or")
    n = 0
    for ep, vis, facts in splits["train"].usable[:20]:
        kw = {"priors": pri, "pool": pools["train"], "facts": facts}
        every = generate(ep, vis, episode_rng(0, ep.episode_id), 10, **kw)
        only = generate(ep, vis, episode_rng(0, ep.episode_id), 10, qtypes=actions, **kw)
        assert [r for r in every if r["qtype"] in actions] == only
        n += len(only)
    assert n > 50


def test_object_questions_ask_at_most_a_share_of_their_candidate_negatives(synth):
    from qagen.corpus.questions import object_negatives
    from qagen.corpus.questions.objects import OUT_OF_SCENE_PAIRS, either_or_negatives, yes_no_negatives

    pri = synth[2]
    limited = 0
    for _, vis, _, rows in _all(synth, max_per_type=12):
        neg = object_negatives(vis, pri.room(vis.room).object_universe)
        n, n_in = len(neg), len(set(neg) & vis.scene)
        no = sum(r["qtype"] == "object_yes_no" and r["answer"] == "no" for r in rows)
        share = n * 7 // 20
        assert no <= yes_no_negatives(n, n_in) == (share if n_in else min(share, OUT_OF_SCENE_PAIRS))
        pairs = sum(r["qtype"] == "object_either_or" for r in rows)
        assert pairs <= either_or_negatives(n, n_in) == n * 8 // 20
        assert pairs <= 5 and no <= 5  # the object types' own cap (OWN_CAP) below the run's 12
        limited += yes_no_negatives(n, n_in) < min(5, n, len(vis.seen))
    assert limited > 0  # the fixture has episodes the limit binds


def test_an_episode_with_no_negative_of_its_own_scene_asks_two_object_yes_no_pairs():
    """Every "no" of such an episode names a type its scene lacks, which knowing the scene
    answers; one candidate of its own scene lifts the limit to the share."""
    from types import SimpleNamespace

    from qagen.corpus.questions.base import Context
    from qagen.corpus.questions.objects import OUT_OF_SCENE_PAIRS, object_yes_no

    pos = [f"Seen{i}" for i in range(8)]
    neg = [f"Other{i:02d}" for i in range(20)]
    priors = SimpleNamespace(object_weights={}, object_neg_weights={},
                             object_seen=dict.fromkeys(pos + neg, 3))

    def asked(scene):
        ctx = Context(None, SimpleNamespace(scene=frozenset(scene)), np.random.default_rng(0), 10, priors,
                      extra={"objects": (pos, neg)}, qtype="object_yes_no")
        return Counter(q.answer for q in object_yes_no(ctx))

    assert asked(pos) == {"yes": OUT_OF_SCENE_PAIRS, "no": OUT_OF_SCENE_PAIRS}
    assert asked(pos + neg[:1]) == {"yes": 5, "no": 5}  # 35 % of 20 candidates is 7, the cap 5


def test_limits_take_arrays_as_the_fit_does():
    from qagen.corpus.questions.objects import either_or_negatives, yes_no_negatives

    n, n_in = np.array([0, 3, 10, 10, 20]), np.array([0, 0, 0, 1, 5])
    assert yes_no_negatives(n, n_in).tolist() == [0, 1, 2, 3, 7]
    assert [int(yes_no_negatives(a, b)) for a, b in zip(n, n_in, strict=True)] == [0, 1, 2, 3, 7]
    assert either_or_negatives(n, n_in).tolist() == [0, 1, 4, 4, 8]


def test_types_with_their_own_cap_keep_it_under_a_larger_run_cap(synth):
    """The yes/no types and object either/or ask at most ten (five pairs) whatever
    --max-per-type; the other types take the run's cap."""
    from qagen.corpus.qtypes import OWN_CAP, TABLE

    most = Counter()
    for _, _, _, rows in _all(synth, max_per_type=16):
        for q, c in Counter(r["qtype"] for r in rows).items():
            most[q] = max(most[q], c)
            assert c <= TABLE[q].cap(16)
    own = {q for q, t in TABLE.items() if t.most is not None}
    assert own == {"object_yes_no", "object_either_or", "simple_action_yes_no", "complex_action_yes_no"}
    assert all(TABLE[q].cap(16) == OWN_CAP and TABLE[q].cap(4) == 4 for q in own)
    assert max(most[q] for q in TABLE if q not in own) > OWN_CAP  # the others do ask more


def test_either_or_option_position_is_balanced(synth):
    asked = 0
    for _, _, _, rows in _all(synth):
        for q in EITHER_OR_QTYPES:
            firsts = [r["answer"] == r["choices"][0] for r in rows if r["qtype"] == q]
            assert abs(sum(firsts) - len(firsts) / 2) <= 0.5  # exact within each episode
            asked += len(firsts)
    assert asked > 0


def test_priors_weights_flatten_per_type_answers(synth):
    """Leak regression: drawing positives uniformly makes frequently seen types mostly "yes";
    the fitted weights bring P(yes | type) back towards 0.5."""
    _, splits, pri, pools = synth
    d = pri.to_json()
    flat = Priors.from_json({**d, "rooms": {r: {**x, "object_weights": {}, "object_neg_weights": {}}
                                            for r, x in d["rooms"].items()}})

    def skew(p):
        yes, tot = Counter(), Counter()
        for ep, vis, facts in splits["train"].usable:
            for seed in range(4):
                for r in generate(ep, vis, episode_rng(seed, ep.episode_id), 10, priors=p, facts=facts,
                                  qtypes=("object_yes_no",)):
                    tot[r["objects"][0]] += 1
                    yes[r["objects"][0]] += r["answer"] == "yes"
        return np.average([abs(yes[t] / tot[t] - 0.5) for t in tot], weights=[tot[t] for t in tot])

    assert skew(pri) < skew(flat)
    assert skew(pri) < 0.15


def test_generate_needs_priors(synth):
    _, splits, _, _ = synth
    ep, vis, facts = splits["train"].usable[0]
    with pytest.raises(ValueError, match="priors"):
        generate(ep, vis, np.random.default_rng(0), 10, priors=None)


def test_pps_sample_draws_each_item_with_its_capped_inclusion_probability():
    """The generator's draws must include each item as often as the priors fit expects."""
    import numpy as np

    from qagen.corpus.prior_fit import _inclusion
    from qagen.corpus.questions.base import capped_pps, pps_sample

    w = np.array([8.0, 4.0, 1.0, 1.0, 0.5, 0.5])
    k = 3
    pi = capped_pps(w, k)
    assert pi.sum() == pytest.approx(k) and pi[0] == 1.0
    assert pi == pytest.approx(_inclusion(np.ones((1, len(w)), bool), w, np.array([float(k)]))[0])
    rng = np.random.default_rng(0)
    counts = np.zeros(len(w))
    n = 20000
    for _ in range(n):
        got = pps_sample(rng, list(range(len(w))), w, k)
        assert len(got) == k == len(set(got))
        counts[got] += 1
    assert counts / n == pytest.approx(pi, abs=0.01)
