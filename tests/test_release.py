"""releases/: every release validates on its own, keeps every file (card included) as it was
made (releases/SHA256SUMS) and stays small; the newest (highest version) is exactly what the
pipeline at hand rebuilds from ALFRED (the committed shards' sha256, the manifest byte for byte,
the configs it carries beside the nine types, ``extended/``, likewise; re-derived answers). An
older release is reproduced from the commit that made it (README, "Releases and versions"), not
from this code."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from qagen.plumbing.fileio import read_json
from qagen.plumbing.releases import (
    RULES_FILE,
    named_configs,
    recorded_sums,
    release_dirs,
    release_rules,
    replay_model_versions,
    sum_problems,
)

from .documented import TRUSTED_PRECISION

ROOT = Path(__file__).resolve().parent.parent / "releases"
RELEASES = release_dirs(ROOT)
NEWEST = RELEASES[-1] if RELEASES else ROOT / "none"
needs_release = pytest.mark.skipif(not RELEASES, reason="no release under releases/ yet")


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@needs_release
@pytest.mark.parametrize("release", RELEASES, ids=lambda p: p.name)
def test_release_validates_with_the_core_alone(release):
    from qagen.release.validate import validate

    report = validate(release)
    assert report.ok, report.text()


@needs_release
@pytest.mark.parametrize("release", RELEASES, ids=lambda p: p.name)
def test_release_keeps_every_file_as_made(release):
    """Its files, card included, are the ones SHA256SUMS recorded when it was made, and the
    manifest's own checksums (shards, priors) agree with that record."""
    sums = sum_problems(release)
    assert sums is not None, f"{ROOT / 'SHA256SUMS'} does not record {release.name}"
    n, problems = sums
    assert not problems, "\n".join(problems)
    recorded = recorded_sums(ROOT)
    manifest = read_json(release / "manifest.json")
    listed = [(s["path"], s["sha256"]) for s in manifest["shards"]]
    listed.append((manifest["inputs"]["priors"]["path"], manifest["inputs"]["priors"]["sha256"]))
    for path, sha in listed:
        assert recorded[f"{release.name}/{path}"] == sha, path
    assert n > len(listed)  # the card, audit, holdout and counts figure are recorded too
    assert f"{release.name}/README.md" in recorded


@needs_release
@pytest.mark.parametrize("release", RELEASES, ids=lambda p: p.name)
def test_release_is_small_and_complete(release):
    manifest = read_json(release / "manifest.json")
    total = sum(p.stat().st_size for p in release.rglob("*") if p.is_file())
    assert total < 40 * 2**20
    splits = {s["split"] for s in manifest["shards"]}
    assert splits == {"train", "valid_seen", "valid_unseen", "ood"}
    for name in ("README.md", "holdout.json", "priors.json", "counts.png", "audit.json"):
        assert (release / name).is_file(), name


@pytest.fixture(scope="module")
def newest() -> Path:
    """The newest release, once it is known to come from this code (else a failure that says so,
    before minutes of replay)."""
    from qagen.corpus.generate import GENERATOR_VERSION
    from replay.objects import REPLAY_MODEL_VERSION

    manifest = read_json(NEWEST / "manifest.json")
    models = set(replay_model_versions(manifest).values())
    recorded = all("replay_model_version" in e for e in manifest["inputs"]["replay"].values())
    if manifest["generator_version"] != GENERATOR_VERSION or models != {REPLAY_MODEL_VERSION}:
        pytest.fail(
            f"{NEWEST.relative_to(ROOT.parent)} was made by generator {manifest['generator_version']} and "
            f"replay model {', '.join(sorted(models))}"
            + ("" if recorded else " (its manifest records none: made before the build recorded it)")
            + f"; this code is generator {GENERATOR_VERSION}, replay model {REPLAY_MODEL_VERSION}: "
            "make the release of this code (`make release`; RELEASE names the folder) and commit it"
        )
    return NEWEST


@pytest.fixture(scope="module")
def full_replay(newest, alfred, tmp_path_factory) -> Path:
    """All three QA splits replayed from ALFRED with the backend the release names."""
    from replay import run_replay

    manifest = read_json(newest / "manifest.json")
    backends = {v["backend"] for v in manifest["inputs"]["replay"].values()}
    if backends != {"geometry"}:
        pytest.skip(f"release replayed with {backends}; only geometry can rerun here")
    out = tmp_path_factory.mktemp("replay")
    run_replay(
        ["train", "valid_seen", "valid_unseen"], out, alfred=alfred, backend="geometry", progress=False
    )
    return out


@needs_release
def test_the_newest_releases_card_renders_from_this_code_as_made(newest):
    """The card's words are the template and its figures the release's files: the newest release,
    which this code made, gets its committed card back byte for byte, and so does every config
    folder it carries (``qagen card`` would otherwise refuse to touch a made release)."""
    from qagen.release.card import config_card, render_card

    assert render_card(newest).encode() == (newest / "README.md").read_bytes()
    for entry in named_configs(read_json(newest / "manifest.json")).values():
        folder = newest / Path(entry["path"]).parent
        assert config_card(folder).encode() == (folder / "README.md").read_bytes(), folder.name


@needs_release
@pytest.mark.alfred
@pytest.mark.slow
def test_rebuild_from_alfred_reproduces_every_shard(newest, full_replay, alfred, tmp_path):
    from qagen.corpus.build import build

    out = tmp_path / "rebuilt"
    committed = read_json(newest / "manifest.json")
    build(full_replay, out, alfred=alfred, max_per_type=committed["max_per_type"], seed=0, progress=False)
    configs = named_configs(committed)
    if configs:  # the configs it carries, built as `make release` builds them (into <out>/<name>/)
        from qagen.corpus.extended.build import build_extended

        assert set(configs) == {"extended"}, configs
        build_extended(full_replay, out, priors=out / "priors.json", seed=committed["seed"], source=alfred)
        for name, entry in configs.items():
            sub = read_json(newest / entry["path"])
            assert _sha(out / entry["path"]) == entry["sha256"] == _sha(newest / entry["path"]), name
            for s in sub["shards"] + sub["episode_shards"]:
                path = Path(entry["path"]).parent / s["path"]
                assert _sha(newest / path) == s["sha256"] == _sha(out / path), path
            for f in ("priors.json", RULES_FILE):
                assert _sha(out / name / f) == _sha(newest / name / f), f"{name}/{f}"
    rebuilt = read_json(out / "manifest.json")
    assert [(s["path"], s["sha256"]) for s in rebuilt["shards"]] == [
        (s["path"], s["sha256"]) for s in committed["shards"]
    ]
    for s in committed["shards"]:
        assert _sha(newest / s["path"]) == s["sha256"] == _sha(out / s["path"])
    assert _sha(out / "priors.json") == _sha(newest / "priors.json")
    # The replay tables themselves rebuild byte for byte too (the manifest records their sha256).
    assert rebuilt["inputs"]["replay"] == committed["inputs"]["replay"]
    assert _sha(out / "manifest.json") == _sha(newest / "manifest.json")
    # The rules it writes beside the manifest are those the release is held to (for one made
    # before builds wrote them, the frozen table's entry for its generator).
    assert read_json(out / RULES_FILE) == release_rules(newest)


@needs_release
@pytest.mark.alfred
def test_valid_splits_rebuild_with_the_release_priors(newest, full_replay, alfred, tmp_path):
    from qagen.corpus.build import build

    out = tmp_path / "valid"
    build(
        full_replay,
        out,
        alfred=alfred,
        splits=("valid_seen", "valid_unseen"),
        priors=newest / "priors.json",
        max_per_type=read_json(newest / "manifest.json")["max_per_type"],
        seed=0,
        include_ood=False,
        progress=False,
    )
    committed = {s["path"]: s["sha256"] for s in read_json(newest / "manifest.json")["shards"]}
    shards = read_json(out / "manifest.json")["shards"]
    assert {s["split"] for s in shards} == {"valid_seen", "valid_unseen"}
    for s in shards:
        assert committed[s["path"]] == s["sha256"] == _sha(out / s["path"])


@needs_release
@pytest.mark.alfred
@pytest.mark.slow
def test_release_answers_rederive_from_alfred(newest, full_replay, alfred):
    from qagen.release.validate import validate

    report = validate(newest, alfred=alfred, replay=full_replay)
    assert report.ok, report.text()


@needs_release
def test_the_trusted_containers_hold_their_floor_on_every_split_of_the_newest_release():
    """The release's fidelity report grades containment on train and both valid splits: the
    types the replay trusts to hide what they hold are exactly those at the floor on all three."""
    from replay.containment import TRUSTED_CONTAINERS, trusted_types

    c = read_json(NEWEST / "fidelity.json").get("containment")
    if c is None:
        pytest.skip(f"{NEWEST.name} predates the containment table")
    assert set(c["trusted"]) == TRUSTED_CONTAINERS
    assert set(trusted_types(c["table"])) == TRUSTED_CONTAINERS
    assert len(c["table"]) == 3 and TRUSTED_CONTAINERS
    for split, types in c["table"].items():
        for t in TRUSTED_CONTAINERS:
            assert types[t]["precision"] >= TRUSTED_PRECISION, (split, t, types[t])


@pytest.mark.skipif(not all((ROOT / v / "manifest.json").is_file() for v in ("v5", "v6")),
                    reason="releases/v5 and releases/v6 are not both made")
def test_v6_asks_v5s_nine_types_row_for_row():
    """Generator 6.0 adds the extended config and leaves the nine types as 5.0 drew them: every
    row of v5 is in v6 with the same question_id, question, answer and evidence (every column), and
    v6 has no other rows of its own."""
    import pyarrow.parquet as pq

    v5, v6 = read_json(ROOT / "v5" / "manifest.json"), read_json(ROOT / "v6" / "manifest.json")
    assert sorted(v5["splits"]) == sorted(v6["splits"])
    for split in v5["splits"]:
        old = pq.read_table(ROOT / "v5" / split)
        new = pq.read_table(ROOT / "v6" / split)
        assert old.num_rows == new.num_rows > 0, split
        assert old.schema.remove_metadata() == new.schema.remove_metadata(), split
        for col in ("question_id", "question", "answer", "evidence_states"):
            assert old.column(col).equals(new.column(col)), (split, col)
        assert old.equals(new), split
    shards = [[(s["path"], s["sha256"]) for s in m["shards"]] for m in (v5, v6)]
    assert shards[0] == shards[1]  # the very files: the nine types' shards are v5's, byte for byte


_FIT = """
import hashlib, sys
from qagen.corpus.buildgen import fit_and_pools, scan_splits
from qagen.corpus.load import SplitTables
scans = scan_splits({{"train": SplitTables.read({replay!r}, "train")}}, fit=True, workers=1)
pri, _ = fit_and_pools(scans, 14, None, workers=1)
print(hashlib.sha256(repr([(r, p.step_weights, p.step_neg_weights, p.object_weights, p.object_neg_weights)
                           for r, p in sorted(pri.rooms.items())]).encode()).hexdigest())
"""


@needs_release
@pytest.mark.alfred
@pytest.mark.slow
def test_the_priors_fit_is_the_same_floats_under_any_string_hash_seed(full_replay):
    """An episode's done steps are a set, whose order follows the process's string hash seed, and
    the fit's sums over them round by their order: read unsorted, PYTHONHASHSEED=37 moved a weight
    of the full train fit in its sixth digit (priors.json, and so the rebuild, differed from the
    release's one run in twelve). The fit is the same to the last bit in every process."""
    import os
    import subprocess
    import sys

    code = _FIT.format(replay=str(full_replay))
    got = {seed: subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                                env=os.environ | {"PYTHONHASHSEED": seed}).stdout.strip()
           for seed in ("0", "37")}
    assert len(set(got.values())) == 1, got
