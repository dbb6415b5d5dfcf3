"""symbolic_tokens: the symbolic frames written as words, embedded with the T5's own table."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from qagen.train.checkpoint import load_checkpoint
from qagen.train.data import Example, collate
from qagen.train.model import FrameT5, build_t5
from qagen.train.symbolic_text import SymbolicTokenFeatures, episode_words, state_phrases, target_words
from qagen.train.tokenizer import build_word_tokenizer
from qagen.train.trainer import train

pytestmark = pytest.mark.train


def test_target_words_say_the_action_as_the_questions_do():
    assert target_words("PickupObject:Vase") == "pick up vase"
    assert target_words("PutObject>SinkBasin") == "put into sink basin"
    assert target_words("GotoLocation:countertop") == "go to countertop"
    assert target_words("ToggleObjectOn:DeskLamp") == "turn on desk lamp"


def test_an_actions_object_and_receptacle_make_one_phrase():
    assert state_phrases(["PutObject:Watch", "PutObject>Dresser"]) == ["put watch into dresser"]
    assert state_phrases(["PutObject>Dresser"]) == ["put into dresser"]
    both = ["PickupObject:Vase", "GotoLocation:countertop"]
    assert state_phrases(both) == ["pick up vase", "go to countertop"]
    vis = [["Cloth"], ["SinkBasin"], []]
    tgt = [["PickupObject:Cloth"], ["PutObject:Cloth", "PutObject>SinkBasin"], []]
    assert episode_words(vis, tgt, 100) == "pick up cloth, cloth, put cloth into sink basin, sink basin"


def test_episode_words_in_state_order_each_type_once():
    vis = [["Cabinet", "CounterTop"], ["Cabinet", "Cloth"], ["Cloth"]]
    tgt = [["GotoLocation:cabinet"], ["GotoLocation:cabinet"], ["PickupObject:Cloth"]]
    text = episode_words(vis, tgt, 100)
    assert text == "go to cabinet, cabinet, countertop, cloth, pick up cloth"
    assert episode_words(vis, None, 100) == "cabinet, countertop, cloth"
    # the cap keeps whole phrases: "go to cabinet," is 4 words, "cabinet," 2
    assert episode_words(vis, tgt, 6) == "go to cabinet, cabinet"


def test_source_reads_the_replay_states(corpus):
    _, replay = corpus
    src = SymbolicTokenFeatures(replay, 256)
    d = pq.read_table(replay / "states/valid_seen.parquet").to_pylist()
    ep = d[0]["episode_id"]
    text = src.frames("valid_seen", ep)
    assert isinstance(text, str) and text
    seen = {t for r in d if r["episode_id"] == ep for t in r["visible_types"]}
    from qagen.plumbing.text import words_of_type

    assert set(text.split(", ")) >= {words_of_type(t) for t in seen}


def test_collate_left_pads_token_frames():
    tok = build_word_tokenizer(["a b c", "was there a b ?", "yes no"])
    exs = [
        Example("q1", "train", "e1", "", "object_yes_no", "was there a b?", "yes"),
        Example("q2", "train", "e2", "", "object_yes_no", "was there a c?", "no"),
        Example("q3", "train", "e1", "", "object_yes_no", "was there a c?", "no"),
    ]
    texts = {"e1": "a, b, c", "e2": "b"}
    b = collate(exs, lambda ex: texts[ex.episode_id], tok, 16, 4)
    assert b.frames.dtype == torch.long and b.frames.shape == (2, 5)  # a , b , c — no eos
    assert b.frame_mask.tolist() == [[1, 1, 1, 1, 1], [0, 0, 0, 0, 1]]
    assert b.frames[1, -1].item() == tok.convert_tokens_to_ids("b")
    assert b.episode_index.tolist() == [0, 1, 0]


def test_tiny_model_learns_presence_from_words():
    """The words representation must let the tiny model read presence within few steps."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        rng = np.random.default_rng(0)
        names = [f"thing{c}" for c in range(6)]
        eps = {f"ep{e:02d}": sorted(set(rng.choice(names, size=int(rng.integers(1, 5))))) for e in range(48)}
        exs = [
            Example(f"{ep}/{n}", "train", ep, "", "object_yes_no", f"was there a {n}?",
                    "yes" if n in v else "no")
            for ep, v in eps.items()
            for n in names
        ]
        texts = {ep: ", ".join(v) for ep, v in eps.items()}
        tok = build_word_tokenizer([*texts.values(), *(t for ex in exs for t in (ex.question, ex.answer))])
        torch.manual_seed(0)
        model = FrameT5(build_t5("tiny", len(tok)), (0, 0, 0), (32,), frame_input="tokens")
        assert model.bridge is None
        opt = torch.optim.Adam(model.parameters(), lr=2e-3)
        frames_of = lambda ex: texts[ex.episode_id]  # noqa: E731
        for _ in range(150):
            model.train()
            batch = collate([exs[i] for i in rng.choice(len(exs), 32, replace=False)], frames_of, tok, 16, 4)
            loss = model(batch)
            opt.zero_grad()
            loss.backward()
            opt.step()
        model.eval()
        b = collate(exs, frames_of, tok, 16, 4, with_labels=False)
        pred = tok.batch_decode(model.generate(b, 3), skip_special_tokens=True)
        acc = float(np.mean([p.strip() == ex.answer for p, ex in zip(pred, exs, strict=True)]))
        assert acc > 0.9, acc
    finally:
        torch.set_num_threads(threads)


def test_train_and_reload_a_tokens_run(cfg_factory):
    cfg = cfg_factory(features="symbolic_tokens", max_frame_tokens=64)
    res = train(cfg)
    ck = load_checkpoint(res["checkpoint"])
    assert ck.model.frame_input == "tokens" and ck.model.bridge is None
    assert ck.features["kind"] == "symbolic_tokens" and ck.features["max_words"] == 64
    assert ck.config.max_frame_tokens == 64


def test_shuffle_examples_mixes_episodes_within_batches(cfg_factory, monkeypatch):
    import qagen.train.trainer as trainer

    seen: list[list[str]] = []
    real = trainer.collate

    def spy(chunk, *a, **k):
        seen.append([ex.episode_id for ex in chunk])
        return real(chunk, *a, **k)

    monkeypatch.setattr(trainer, "collate", spy)
    train(cfg_factory(questions_per_type=3, batch_size=8, shuffle_examples=False))
    plain, seen[:] = list(seen), []
    out = str(cfg_factory().out) + "-s"
    cfg = cfg_factory(questions_per_type=3, batch_size=8, shuffle_examples=True, out=out)
    train(cfg)
    mixed = list(seen)
    assert sorted(sum(plain, [])) == sorted(sum(mixed, []))  # the same examples, another order
    assert max(len(set(b)) for b in mixed) > max(len(set(b)) for b in plain)
