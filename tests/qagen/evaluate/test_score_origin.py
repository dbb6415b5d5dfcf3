"""``qagen score`` cannot mislead: predictions for another release are refused in one line with
no table, a count may be a JSON number, a carried config's rows leave the release's categories
as they were, Table 2's words ship with the release, and exact match needs no extra."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import orjson
import pandas as pd
import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.corpus.build import build
from qagen.corpus.extended.build import build_extended
from qagen.evaluate.aliases import ALIASES_FILE, aliases_table, read_aliases, write_aliases
from qagen.evaluate.prompts import prompt_records, release_fingerprint, write_jsonl
from qagen.evaluate.readers import read
from qagen.evaluate.score import ForeignPredictions, read_predictions, score
from qagen.plumbing.errors import DataError
from qagen.plumbing.text import type_words

from ..qa_synth import write_replay
from ..shard_edit import split_table

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """(release, rule predictions of its valid_seen prompts, other): ``other`` is the same corpus
    built with another seed, a release whose ids ask other questions."""
    replay = write_replay(tmp_path_factory.mktemp("replay"))
    release = tmp_path_factory.mktemp("a") / "r"
    build(replay, release, alfred=False, progress=False)
    build_extended(replay, release, priors=release / "priors.json")
    other = tmp_path_factory.mktemp("b") / "r"
    build(replay, other, alfred=False, progress=False, seed=1)
    return release, read(prompt_records(release, None, "valid_seen")), other


def _cli(preds, release, tmp_path, name="p.jsonl"):
    path = tmp_path / name
    write_jsonl(path, preds)
    return path, CliRunner().invoke(app, ["score", str(path), "--release", str(release)])


def test_predictions_for_another_release_fail_in_one_line_with_no_table(both, tmp_path):
    release, preds, other = both
    path, r = _cli(preds, other, tmp_path)
    assert r.exit_code == 1
    assert r.stdout == ""
    assert r.stderr == (
        f"qagen: error: {path}: {len(preds):,} predictions of {len(preds):,} were made for another release "
        f"(line 1: release {release_fingerprint(release)[:19]}…), not {other} "
        f"({release_fingerprint(other)[:19]}…); score them against the release their prompts came from\n")
    # against their own release the same file scores cleanly
    _, r = _cli(preds, release, tmp_path)
    assert r.exit_code == 0, r.output


def test_an_id_that_asks_another_question_is_caught_without_a_fingerprint(both, tmp_path):
    release, preds, other = both
    theirs = pd.concat([pd.read_parquet(other / s) for s in ("valid_seen", "ood")]).set_index("question_id")
    bare = [{k: v for k, v in p.items() if k != "release"} for p in preds]
    differ = [(n, p) for n, p in enumerate(bare, 1) if p["question_id"] in theirs.index
              and theirs.loc[p["question_id"], "question"] != p["question"]]
    assert differ  # another seed asks other questions under the same ids
    n, first = differ[0]
    path, r = _cli(bare, other, tmp_path)
    assert r.exit_code == 1 and r.stdout == ""
    assert r.stderr == (
        f"qagen: error: {path}: {len(differ):,} predictions of {len(bare):,} name a question that {other} "
        f"asks otherwise under the same id, e.g. line {n}, {first['question_id']}: {first['question']!r}, "
        f"here {theirs.loc[first['question_id'], 'question']!r}; predictions for another release?\n")
    # white space aside, the release's own questions pass
    spaced = [p | {"question": "  " + p["question"].replace(" ", "  ")} for p in bare]
    assert score(release, spaced)["problems"]["unknown"] == 0
    with pytest.raises(ForeignPredictions):
        score(release, [bare[0] | {"question": "was there a dragon?"}])


def test_predictions_that_say_nothing_of_their_origin_get_a_note(both, tmp_path):
    release, preds, _ = both
    bare = [{"question_id": p["question_id"], "prediction": p["prediction"]} | (
        {"column": p["column"]} if p.get("column") else {}) for p in preds]
    _, r = _cli(bare, release, tmp_path)
    assert r.exit_code == 0
    assert r.stderr.startswith("note: no prediction carries its question or release fingerprint")


def test_a_count_may_be_a_json_number(tmp_path):
    (tmp_path / "p.jsonl").write_text('{"question_id": "a", "prediction": 2}\n'
                                      '{"question_id": "b", "prediction": 3.0}\n'
                                      '{"question_id": "c", "prediction": "no"}\n')
    assert [p["prediction"] for p in read_predictions(tmp_path / "p.jsonl")] == ["2", "3", "no"]
    pd.DataFrame({"question_id": ["a"], "prediction": [1]}).to_parquet(tmp_path / "p.parquet")
    assert read_predictions(tmp_path / "p.parquet")[0]["prediction"] == "1"
    for bad, kind in (("true", "bool"), ("2.5", "float"), ('["2"]', "list")):
        (tmp_path / "q.jsonl").write_text(f'{{"question_id": "a", "prediction": {bad}}}\n')
        with pytest.raises(DataError, match=rf"q.jsonl: line 1: prediction must be a string or a whole "
                                            rf"number, got {kind}"):
            read_predictions(tmp_path / "q.jsonl")


def test_mixing_the_configs_leaves_each_config_s_rows_unchanged(both):
    release, _, _ = both
    nine = split_table(release, "valid_seen").to_pandas()
    ext = split_table(release / "extended", "valid_seen").to_pandas()
    # right on the nine's temporal rows but wrong elsewhere, right on every extended row
    p9 = [{"question_id": q, "prediction": a if c == "temporal" else "wrong"}
          for q, a, c in zip(nine["question_id"], nine["answer"], nine["category"], strict=True)]
    pe = [{"question_id": q, "prediction": a} for q, a in zip(ext["question_id"], ext["answer"], strict=True)]
    alone, mixed = score(release, p9)["scores"]["seen"], score(release, p9 + pe)["scores"]["seen"]
    assert {k: v for k, v in mixed.items() if k in alone} == alone
    extra = {k for k in mixed if k not in alone}
    assert set(ext["qtype"]) <= extra
    cats = {k for k in extra if k.startswith("category:")}
    assert cats == {f"category:extended:{c}" for c in ext["category"]}
    assert all(mixed[k]["accuracy"] == 1.0 for k in cats)
    # the config scored alone has the same numbers under its own categories
    own = score(release / "extended", pe)["scores"]["seen"]
    assert {k: own[k.replace("extended:", "")] for k in cats} == {k: mixed[k] for k in cats}


def test_the_alias_table_ships_with_the_release_and_table_2_reads_it(both, tmp_path):
    src, _, _ = both
    release = tmp_path / "r"
    shutil.copytree(src, release)
    assert read_aliases(release) is None  # a release made before the file: the code's words
    path = write_aliases(release)
    assert path == release / ALIASES_FILE
    first = path.read_bytes()
    write_aliases(release)
    assert path.read_bytes() == first  # the same release, the same bytes
    table = read_aliases(release)
    assert table == aliases_table(release) and table["ButterKnife"] == type_words("ButterKnife")
    assert read_aliases(release / "extended") == table  # a config folder reads its parent's
    # long summaries that name nothing, object questions answered right: every object the
    # reference summary names is one the predicted summary misses
    q = pd.read_parquet(release / "valid_seen")
    preds = [{"question_id": i, "prediction": "nothing" if t == "long_summary" else a}
             for i, t, a in zip(q["question_id"], q["qtype"], q["answer"], strict=True)]
    rep = score(release, preds)
    assert rep["aliases"] == str(path)
    answered = rep["error_overlap"]["seen"]["object_yes_no"]["answered"]
    assert answered > 0
    # a table whose words no summary holds: no reference summary names an object, Table 2 is empty
    doc = orjson.loads(path.read_bytes())
    path.write_bytes(orjson.dumps(doc | {"types": {t: ["zz-never"] for t in doc["types"]}}))
    assert "object_yes_no" not in score(release, preds)["error_overlap"].get("seen", {})


BLOCKER = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {"rouge_score", "sacrebleu", "torch", "transformers"}:
            raise ImportError("blocked optional dependency: " + name)
sys.meta_path.insert(0, Block())
"""


def test_exact_match_and_the_tables_need_no_extra(both, tmp_path):
    release, preds, _ = both
    path = tmp_path / "p.jsonl"
    write_jsonl(path, preds)
    (tmp_path / "sitecustomize.py").write_text(BLOCKER)
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{ROOT}")
    code = "import rouge_score"
    assert subprocess.run([sys.executable, "-c", code], env=env, capture_output=True).returncode != 0
    r = subprocess.run([sys.executable, "-m", "qagen.cli", "score", str(path), "--release", str(release),
                        "--json"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stderr.startswith("note: no ROUGE or BLEU of the summaries: they need the score extra")
    rep = orjson.loads(r.stdout)
    assert rep["missing_metrics"] == ["rouge", "bleu"]
    assert rep["scores"]["seen"]["category:object"]["accuracy"] == 1.0
    assert "bleu" not in rep["scores"]["seen"]["long_summary"]
    assert rep["scores"] == score(release, preds)["scores"] | {
        "seen": {k: {m: v for m, v in cell.items() if m not in ("rouge1", "rouge2", "rougeL", "bleu")}
                 for k, cell in score(release, preds)["scores"]["seen"].items()}}
