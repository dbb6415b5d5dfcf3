"""Loading a release with nothing but third-party readers: every split, the manifest's row counts,
the column types the card documents (pandas, pyarrow.dataset, duckdb, polars, datasets)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from qagen.plumbing.fileio import read_json
from qagen.plumbing.schema import QA_ARROW_SCHEMA
from qagen.release.card import render_card
from qagen.release.card_tables import READER_TYPES

from ...extras import need
from ..release_synth import RELEASE_V1, write_release

pytestmark = pytest.mark.loaders
# Column -> documented type per reader, in READER_TYPES order: arrow, pandas, duckdb, polars, datasets.
DOC = {f.name: READER_TYPES[f.type] for f in QA_ARROW_SCHEMA}
# Neither release read here has the episodes config, nor the evidence_states that index it.
QA_COLUMNS = tuple(c for c in QA_ARROW_SCHEMA.names if c != "evidence_states")


@pytest.fixture(
    scope="module",
    params=[
        "synthetic",
        pytest.param(
            "v1",
            marks=pytest.mark.skipif(
                not (RELEASE_V1 / "manifest.json").exists(), reason="releases/v1 not built yet"
            ),
        ),
    ],
)
def release(request, tmp_path_factory) -> Path:
    if request.param == "v1":
        return RELEASE_V1
    rel = write_release(tmp_path_factory.mktemp("load") / "r", rows_per_shard=900)
    (rel / "README.md").write_text(render_card(rel))  # the card's configs drive load_dataset(folder)
    return rel


def _splits(release: Path) -> dict[str, int]:
    """Rows per split, as the manifest says: never empty, so a reader's loop over it checks something."""
    out = {s: v["rows"] for s, v in read_json(release / "manifest.json")["splits"].items()}
    assert out and all(n > 0 for n in out.values()), out
    return out


def test_pandas(release):
    import pandas as pd

    for split, n in _splits(release).items():
        df = pd.read_parquet(release / split)
        assert len(df) == n and tuple(df.columns) == QA_COLUMNS
        for col in QA_COLUMNS:
            want = DOC[col][1]
            if want.startswith("object"):
                assert df[col].dtype == object and all(isinstance(x, str) for x in df[col].iloc[0])
            else:
                assert str(df[col].dtype) == want, (col, df[col].dtype)


def test_pyarrow_dataset(release):
    import pyarrow.dataset as ds

    for split, n in _splits(release).items():
        table = ds.dataset(release / split, format="parquet").to_table()
        assert table.num_rows == n
        # Parquet names a list's child "element"; the Arrow types are the contract's all the same.
        assert [f.name for f in table.schema] == list(QA_COLUMNS)
        for f in table.schema:
            assert f.type.equals(QA_ARROW_SCHEMA.field(f.name).type, check_metadata=False), f
            assert re.sub(r"list<\w+: ", "list<", str(f.type)) == DOC[f.name][0]


def test_duckdb(release):
    need("loaders")
    import duckdb

    con = duckdb.connect()
    for split, n in _splits(release).items():
        rel = con.sql(f"SELECT * FROM read_parquet('{release / split}/*.parquet')")
        assert rel.columns == list(QA_COLUMNS)
        assert [str(t) for t in rel.types] == [DOC[c][2] for c in QA_COLUMNS]
        count = con.execute(f"SELECT count(*) FROM read_parquet('{release / split}/*.parquet')").fetchone()
        assert count[0] == n


def test_polars(release):
    need("loaders")
    import polars as pl

    for split, n in _splits(release).items():
        lf = pl.scan_parquet(release / split / "*.parquet")
        schema = lf.collect_schema()
        assert list(schema) == list(QA_COLUMNS)
        assert [str(t) for t in schema.values()] == [DOC[c][3] for c in QA_COLUMNS]
        assert lf.select(pl.len()).collect().item() == n


@pytest.fixture
def hf_offline(tmp_path, monkeypatch):
    """datasets must not reach for the network: offline switches, and a private cache."""
    need("loaders")
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    import datasets.config

    monkeypatch.setattr(datasets.config, "HF_DATASETS_OFFLINE", True, raising=False)
    monkeypatch.setattr(datasets.config, "HF_HUB_OFFLINE", True, raising=False)
    return tmp_path / "cache"


def _check_hf(dsd, splits: dict[str, int]) -> None:
    assert set(dsd) == set(splits)
    for split, n in splits.items():
        d = dsd[split]
        assert d.num_rows == n and d.column_names == list(QA_COLUMNS)
        assert [repr(d.features[c]) for c in QA_COLUMNS] == [DOC[c][4] for c in QA_COLUMNS]


def test_datasets_parquet_data_files(release, hf_offline):
    from datasets import load_dataset

    splits = _splits(release)
    files = {s: str(release / s / "*.parquet") for s in splits}
    _check_hf(load_dataset("parquet", data_files=files, cache_dir=str(hf_offline)), splits)


def test_datasets_release_folder_via_card_configs(release, hf_offline):
    from datasets import load_dataset

    assert os.environ["HF_DATASETS_OFFLINE"] == "1"
    _check_hf(load_dataset(str(release), cache_dir=str(hf_offline)), _splits(release))


@pytest.fixture(scope="module")
def built_release(tmp_path_factory) -> Path:
    """The nine types and the extended config built from the hand-made replay, in this code's
    layout (question rows, annotations, episodes; the same again in extended/), with its cards."""
    need("loaders")
    from qagen.corpus.build import build
    from qagen.corpus.extended.build import build_extended
    from qagen.release.card import write_card

    from ..qa_synth import write_replay

    replay = write_replay(tmp_path_factory.mktemp("replay"))
    out = tmp_path_factory.mktemp("built") / "r"
    build(replay, out, alfred=False, progress=False)
    build_extended(replay, out, priors=out / "priors.json")
    write_card(out)
    return out


def _load_every_config(folder: Path, configs, cache: Path) -> set[str]:
    """load_dataset(folder, name) for each (name, split → files) of ``configs``: each split has the
    rows and the columns of its own shards, and nothing of another config's."""
    import pyarrow.parquet as pq
    from datasets import load_dataset

    for name, files in configs:
        dsd = load_dataset(str(folder), name, cache_dir=str(cache))
        assert list(dsd) == list(files), name
        for split, glob in files.items():
            shards = sorted(folder.glob(glob))
            assert shards, glob
            assert dsd[split].num_rows == sum(pq.read_metadata(p).num_rows for p in shards), (name, split)
            assert dsd[split].column_names == pq.read_schema(shards[0]).names, (name, split)
    return {name for name, _ in configs}


def test_datasets_opens_every_config_of_a_release_and_of_its_config_folder(built_release, hf_offline):
    from qagen.release.card_tables import hf_configs
    from qagen.release.configs import folder_configs
    from qagen.release.stats import read_manifest

    manifest = read_manifest(built_release)
    names = _load_every_config(built_release, hf_configs(built_release, manifest), hf_offline)
    assert {"default", "episodes", "extended", "extended_episodes"} <= names
    if manifest.get("annotation_shards"):
        assert {"annotations", "extended_annotations"} <= names
    # the config folder alone: its README.md declares its configs, so its episode shards stay apart
    ext = built_release / "extended"
    want = {n.removeprefix("extended_") if n != "extended" else "default"
            for n in names if n.startswith("extended")}
    assert _load_every_config(ext, folder_configs(read_manifest(ext)), hf_offline) == want
    # the default question rows are the same rows whichever folder they are opened from
    from datasets import load_dataset

    here = load_dataset(str(ext), cache_dir=str(hf_offline))
    above = load_dataset(str(built_release), "extended", cache_dir=str(hf_offline))
    assert {s: d.num_rows for s, d in here.items()} == {s: d.num_rows for s, d in above.items()}


def test_without_its_card_a_config_folder_mixes_its_configs(built_release, hf_offline, tmp_path):
    """Why the config folder carries a README.md: datasets otherwise reads every parquet file
    below it as one config, and the episode rows do not cast to the question rows."""
    import shutil

    from datasets import load_dataset
    from datasets.exceptions import DatasetGenerationError

    bare = tmp_path / "extended"
    shutil.copytree(built_release / "extended", bare)
    (bare / "README.md").unlink()
    with pytest.raises(DatasetGenerationError) as e:
        load_dataset(str(bare), cache_dir=str(hf_offline))
    assert "Couldn't cast" in str(e.value.__cause__)
