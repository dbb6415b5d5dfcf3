"""The scene-balanced subset and the Croissant metadata of a release (qagen subset, qagen croissant)."""

from __future__ import annotations

import shutil

import pytest
from typer.testing import CliRunner

from qagen.cli import app
from qagen.plumbing.fileio import read_json
from qagen.plumbing.releases import newest_release
from qagen.release.croissant import CROISSANT_FILE, croissant
from qagen.release.subset import SUBSET_FILE, scene_balanced

from ...extras import need
from ..release_synth import RELEASE_V1
from ..shard_edit import split_table

NEWEST = newest_release(RELEASE_V1.parent)


@pytest.fixture(scope="module")
def release(built, tmp_path_factory):
    need("audit")  # qagen subset draws by the audit's scene baseline
    copy = tmp_path_factory.mktemp("bench") / "r"
    shutil.copytree(built[1], copy)
    runner = CliRunner()
    for cmd in (["subset", str(copy), "--seed", "3"], ["croissant", str(copy)]):
        done = runner.invoke(app, cmd)
        assert done.exit_code == 0, done.output
    return copy


def test_the_subset_balances_answers_against_every_baseline(release):
    s = read_json(release / SUBSET_FILE)
    vs = split_table(release, "valid_seen").to_pandas()
    ids = s["question_ids"]
    assert ids == sorted(set(ids)) and set(ids) <= set(vs["question_id"])
    picked = vs[vs["question_id"].isin(s["question_ids"])]
    assert set(picked["category"]) == {"object"} and s["rows"] == len(picked)
    for q, e in s["qtypes"].items():
        rows = picked[picked["qtype"] == q]
        assert e["rows"] == len(rows)
        first = rows["answer"] == (rows["choices"].str[0] if q.endswith("either_or") else "yes")
        assert first.sum() * 2 == len(rows), q  # yes as often as no, first option as the second
        # balanced within every combination of the baselines' answers: none beats one half
        assert max(e["accuracy"].values()) <= 0.5, (q, e["accuracy"])
    # a seed draws the kept rows: the same seed the same subset, another seed the same sizes
    assert scene_balanced(release, seed=3) == s
    other = scene_balanced(release, seed=4)
    sizes = {q: e["rows"] for q, e in s["qtypes"].items()}
    assert {q: e["rows"] for q, e in other["qtypes"].items()} == sizes


def test_balance_keeps_equal_sides_per_signature():
    import numpy as np

    from qagen.release.subset import balance

    positive = np.array([True, True, True, False, True, False, False])
    signature = [(1,), (1,), (1,), (1,), (0,), (0,), (0,)]
    keep = balance(positive, signature, np.random.default_rng(0))
    assert len(keep) == 4 and positive[keep].sum() == 2
    assert 3 in keep and 4 in keep  # the smaller side of each signature is kept whole


def test_croissant_validates_with_mlcroissant_and_reads_both_record_sets(release):
    mlc = pytest.importorskip("mlcroissant")
    meta = read_json(release / CROISSANT_FILE)
    assert meta == croissant(release)
    # the annotations config, from generator 7, holds the question rows' analysis columns
    annotations = ["annotations"] if read_json(release / "manifest.json").get("annotation_shards") else []
    assert [r["name"] for r in meta["recordSet"]] == ["questions", *annotations, "episodes"]
    ds = mlc.Dataset(jsonld=str(release / CROISSANT_FILE))  # raises on a metadata error
    first = next(iter(ds.records("episodes")))
    assert first["episodes/state_idx"] == 0
    questions = sum(1 for _ in ds.records("questions"))
    assert questions == sum(s["rows"] for s in read_json(release / "manifest.json")["shards"])


def test_croissant_rejects_a_broken_record_set(release, tmp_path):
    mlc = pytest.importorskip("mlcroissant")
    meta = croissant(release)
    meta["recordSet"][1]["field"][0]["source"]["fileSet"]["@id"] = "no-such-files"
    bad = tmp_path / CROISSANT_FILE
    bad.write_text(__import__("json").dumps(meta))
    with pytest.raises(mlc.ValidationError):
        mlc.Dataset(jsonld=str(bad))


@pytest.mark.skipif(NEWEST is None or not (NEWEST / SUBSET_FILE).is_file(),
                    reason="the newest release has no scene-balanced subset")
def test_the_newest_releases_subset_tells_nothing_by_scene_text_or_room():
    s = read_json(NEWEST / SUBSET_FILE)
    objects = sum(e["rows"] for e in s["qtypes"].values())
    assert s["split"] == "valid_seen" and objects >= 500
    for q, e in s["qtypes"].items():
        assert e["accuracy"]["scene_majority"] <= 0.55, q
        assert e["text_best"] <= e["text_target"], q
        if e.get("memory_best") is not None:  # releases before generator 7 balanced one baseline only
            assert e["memory_best"] <= 0.55, q
        assert e["room_best"] <= {"object_yes_no": 0.55, "object_either_or": 0.60}[q], q
    mlc = pytest.importorskip("mlcroissant")
    mlc.Dataset(jsonld=str(NEWEST / CROISSANT_FILE))


@pytest.mark.loaders
def test_the_card_of_a_release_with_episodes_loads_both_configs_with_datasets(release, tmp_path, monkeypatch):
    pytest.importorskip("datasets")
    import datasets.config
    import yaml
    from datasets import load_dataset

    from qagen.release.card import write_card

    for var in ("HF_DATASETS_OFFLINE", "HF_HUB_OFFLINE"):
        monkeypatch.setenv(var, "1")
        monkeypatch.setattr(datasets.config, var, True, raising=False)
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    text = write_card(release).read_text()
    meta = yaml.safe_load(text.split("---\n", 2)[1])
    m = read_json(release / "manifest.json")
    annotations = ["annotations"] if m.get("annotation_shards") else []
    assert [c["config_name"] for c in meta["configs"]] == ["default", *annotations, "episodes"]
    assert "## Episodes, evidence and evaluation" in text and "### Scene-balanced subset" in text
    questions = load_dataset(str(release), cache_dir=str(tmp_path / "c"))
    # the evidence sits beside the question only in releases without an annotations config
    assert ("evidence_states" in questions["valid_seen"].column_names) == (not annotations)
    episodes = load_dataset(str(release), "episodes", cache_dir=str(tmp_path / "c"))
    for s in ("train", "valid_seen", "valid_unseen"):
        assert episodes[s].num_rows == sum(e["rows"] for e in m["episode_shards"] if e["split"] == s)
