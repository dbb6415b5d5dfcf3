"""qagen.plumbing.releases: which folders under releases/ are releases, and which one is the newest."""

from __future__ import annotations

from qagen.plumbing.fileio import write_json
from qagen.plumbing.releases import (
    generator_major,
    newest_release,
    release_dirs,
    release_number,
    replay_model_versions,
)


def _release(root, name, manifest=True):
    d = root / name
    d.mkdir(parents=True)
    if manifest:
        write_json(d / "manifest.json", {"generator_version": "1.0"})
    return d


def test_the_newest_is_the_highest_number_not_the_last_name(tmp_path):
    for name in ("v1", "v2", "v10", "v9"):
        _release(tmp_path, name)
    assert [p.name for p in release_dirs(tmp_path)] == ["v1", "v2", "v9", "v10"]
    assert newest_release(tmp_path) == tmp_path / "v10"


def test_folders_that_are_not_releases_are_left_out(tmp_path):
    _release(tmp_path, "v1")
    _release(tmp_path, "v2")
    _release(tmp_path, "v3", manifest=False)  # a build not finished (no manifest yet)
    _release(tmp_path, "v4.tmp")  # make release's staging folder
    _release(tmp_path, "v05")
    _release(tmp_path, "v0")
    _release(tmp_path, "latest")
    (tmp_path / "v7").write_text("a file, not a folder")
    assert [p.name for p in release_dirs(tmp_path)] == ["v1", "v2"]
    assert newest_release(tmp_path) == tmp_path / "v2"


def test_no_releases(tmp_path):
    assert release_dirs(tmp_path / "absent") == [] and newest_release(tmp_path) is None
    assert release_number("v12") == 12 and release_number("v1.tmp") is None


def test_versions_read_from_the_manifest():
    assert generator_major({"generator_version": "2.0"}) == 2
    assert generator_major({"generator_version": "1.1"}) == 1
    assert generator_major({"generator_version": "?"}) == 0 and generator_major({}) == 0
    m = {"inputs": {"replay": {"train": {"backend": "geometry", "replay_model_version": "2"},
                               "valid_seen": {"backend": "geometry"}}}}
    # a manifest from before the field (releases/v1) was made with the first geometry model
    assert replay_model_versions(m) == {"train": "2", "valid_seen": "1"}
