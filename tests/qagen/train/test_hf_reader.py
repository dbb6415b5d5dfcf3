"""``qagen prompts --model``: a local Hugging Face model (causal and seq2seq) reads the prompts;
tiny random models built from a config and saved to a temp folder, nothing downloaded."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import json

import pytest
from typer.testing import CliRunner

from ..shard_edit import split_table

pytestmark = pytest.mark.train


def _save_tiny(kind: str, folder, texts):
    from transformers import GPT2Config, GPT2LMHeadModel, T5Config, T5ForConditionalGeneration

    from qagen.train.tokenizer import build_word_tokenizer

    tok = build_word_tokenizer(texts)
    if kind == "causal":
        cfg = GPT2Config(vocab_size=len(tok), n_positions=128, n_embd=16, n_layer=1, n_head=2,
                         bos_token_id=tok.eos_token_id, eos_token_id=tok.eos_token_id)
        model = GPT2LMHeadModel(cfg)
    else:
        cfg = T5Config(vocab_size=len(tok), d_model=16, d_ff=32, d_kv=8, num_layers=1, num_heads=2,
                       decoder_start_token_id=tok.pad_token_id, pad_token_id=tok.pad_token_id,
                       eos_token_id=tok.eos_token_id)
        model = T5ForConditionalGeneration(cfg)
    model.save_pretrained(folder)
    tok.save_pretrained(folder)
    return folder


@pytest.mark.parametrize("kind", ["causal", "seq2seq"])
def test_a_local_model_answers_the_prompts_and_the_answers_score(kind, tmp_path):
    from qagen.cli import app
    from qagen.corpus.build import build

    from ..qa_synth import write_replay

    replay = write_replay(tmp_path / "replay")
    release = tmp_path / "release"
    build(replay, release, alfred=False, progress=False)

    texts = split_table(release, "valid_seen").to_pandas()["question"].tolist() + ["step saw walk moves"]
    model = _save_tiny(kind, tmp_path / kind, texts)
    out = tmp_path / "p.jsonl"
    args = ["prompts", "--release", str(release), "--split", "valid_seen", "--replay", str(replay),
            "--out", str(out), "--model", str(model), "--limit", "6", "--max-new-tokens", "4", "-q"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    preds = [json.loads(line) for line in (tmp_path / "p.predictions.jsonl").read_text().splitlines()]
    prompts = [json.loads(line) for line in out.read_text().splitlines()]
    assert [p["question_id"] for p in preds] == [p["question_id"] for p in prompts] and len(preds) == 6
    assert all(isinstance(p["prediction"], str) and "\n" not in p["prediction"] for p in preds)
    again = CliRunner().invoke(app, [*args[:-9], "--out", str(tmp_path / "q.jsonl"), *args[-7:]])
    assert again.exit_code == 0  # greedy: the same answers twice
    assert (tmp_path / "q.predictions.jsonl").read_bytes() == (tmp_path / "p.predictions.jsonl").read_bytes()
    s = CliRunner().invoke(app, ["score", str(tmp_path / "p.predictions.jsonl"), "--release", str(release)])
    assert s.exit_code == 3 and "missing: " in s.stderr  # 6 prompts of the split: a partial submission
    r = CliRunner().invoke(app, [*args, "--rule"])
    assert r.exit_code == 2 and "choose one reader" in r.stderr
