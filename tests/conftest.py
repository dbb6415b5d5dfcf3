"""Shared fixtures: the real ALFRED data (valid splits) and its ingested episodes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from qagen.sources.alfred import AlfredNotFound, AlfredSource, default_alfred_path

FIXTURES = Path(__file__).parent / "fixtures"


def _alfred() -> AlfredSource | None:
    try:
        return AlfredSource(default_alfred_path())
    except AlfredNotFound:
        return None


@pytest.fixture(scope="session")
def alfred() -> AlfredSource:
    src = _alfred()
    if src is None:
        if os.environ.get("CI"):
            pytest.fail("CI needs the real ALFRED data in ../shared/alfred or ALFRED_DATA")
        pytest.skip("ALFRED data not found (set ALFRED_DATA)")
    return src


@pytest.fixture(scope="session")
def work_dir(tmp_path_factory, alfred) -> Path:
    """A work folder with valid_seen and valid_unseen ingested once per session."""
    from qagen.sources.ingest import ingest

    d = tmp_path_factory.mktemp("work")
    ingest(alfred, ["valid_seen", "valid_unseen"], d, progress=False)
    return d
