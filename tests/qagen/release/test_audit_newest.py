"""The newest release's audit.json (the source of its card's and README.md's audit tables) is what
``qagen.release.audit.audit`` computes from its shards today, for the release and each config it
names (its extended folder)."""

from __future__ import annotations

from pathlib import Path

import orjson
import pytest

from qagen.plumbing.fileio import read_json
from qagen.plumbing.releases import named_configs, newest_release
from qagen.release.stats import read_manifest

from ...extras import need

NEWEST = newest_release(Path(__file__).resolve().parents[3] / "releases")


def _folders() -> list[Path]:
    if NEWEST is None or not (NEWEST / "audit.json").is_file():
        return []
    configs = named_configs(read_manifest(NEWEST)).values()
    return [NEWEST, *(NEWEST / Path(e["path"]).parent for e in configs)]


def _differences(got, want, path: str = "") -> list[str]:
    """Where two JSON values differ, as ``a.b.c: got != want`` (the first few are enough)."""
    if isinstance(got, dict) and isinstance(want, dict):
        out = [f"{path}.{k}: only in the recomputed audit" for k in got.keys() - want.keys()]
        out += [f"{path}.{k}: only in audit.json" for k in want.keys() - got.keys()]
        for k in sorted(got.keys() & want.keys()):
            out += _differences(got[k], want[k], f"{path}.{k}")
        return out
    if isinstance(got, list) and isinstance(want, list) and len(got) == len(want):
        return [d for i, (g, w) in enumerate(zip(got, want, strict=True))
                for d in _differences(g, w, f"{path}[{i}]")]
    return [] if got == want else [f"{path}: {got!r} != {want!r}"]


@pytest.mark.slow
@pytest.mark.parametrize("folder", _folders(), ids=lambda p: str(p.relative_to(NEWEST.parent)))
def test_the_newest_releases_audit_json_is_recomputed_exactly(folder):
    need("audit")
    from qagen.release.audit import audit

    want = read_json(folder / "audit.json")
    # as written: through JSON, so tuples become lists and keys strings, as in the file
    got = orjson.loads(orjson.dumps(audit(folder, want["train_split"], want["eval_splits"])))
    assert want["qtypes"], f"{folder / 'audit.json'}: no qtypes"
    diff = _differences(got, want)
    assert not diff, f"{folder / 'audit.json'} is not what the audit computes now:\n" + "\n".join(diff[:20])


def test_the_newest_release_has_an_audit_for_each_config():
    """The parametrized test above must not pass by finding nothing to recompute."""
    if NEWEST is None:
        pytest.skip("no release built yet")
    folders = _folders()
    assert folders and folders[0] == NEWEST
    assert all((f / "audit.json").is_file() for f in folders)
    assert len(folders) == 1 + len(named_configs(read_manifest(NEWEST)))


def test_differences_name_the_path_of_each_change():
    want = {"qtypes": {"a": {"best": 0.5, "splits": [1, 2]}}, "x": 1}
    got = {"qtypes": {"a": {"best": 0.51, "splits": [1, 3]}}, "y": 1}
    assert sorted(_differences(got, want)) == [
        ".qtypes.a.best: 0.51 != 0.5", ".qtypes.a.splits[1]: 3 != 2",
        ".x: only in audit.json", ".y: only in the recomputed audit",
    ]
    assert _differences(want, want) == []
