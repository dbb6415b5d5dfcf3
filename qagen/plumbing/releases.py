"""The releases of the corpus: ``releases/v<N>/`` folders, each a release with its manifest.

The newest release is the one with the highest N, and only it is expected to rebuild byte for
byte from the code at hand; an older one is reproduced by checking out the commit that made it
(README, "Releases and versions"). Folders that are not ``v<N>`` (``v2.tmp`` while ``make
release`` writes it, ``v02``, notes) or that hold no ``manifest.json`` are not releases.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

_NAME = re.compile(r"^v([1-9][0-9]*)$")
# Manifests written before the build recorded the replay model's version (releases/v1) were
# made with the first geometry model.
FIRST_REPLAY_MODEL_VERSION = "1"


def release_number(path: str | Path) -> int | None:
    """N of a folder named ``v<N>``, else None."""
    m = _NAME.match(Path(path).name)
    return int(m.group(1)) if m else None


def release_dirs(root: str | Path) -> list[Path]:
    """Every release under ``root``, oldest first."""
    root = Path(root)
    if not root.is_dir():
        return []
    found = [p for p in root.iterdir()
             if p.is_dir() and release_number(p) and (p / "manifest.json").is_file()]
    return sorted(found, key=release_number)


def newest_release(root: str | Path) -> Path | None:
    """The release with the highest version under ``root`` (None when there is none)."""
    dirs = release_dirs(root)
    return dirs[-1] if dirs else None


def generator_major(manifest: dict[str, Any]) -> int:
    """The major part of the manifest's ``generator_version`` ("2.0" → 2; unreadable → 0)."""
    try:
        return int(str(manifest.get("generator_version", "0")).split(".")[0])
    except ValueError:
        return 0


def replay_model_versions(manifest: dict[str, Any]) -> dict[str, str]:
    """The replay model version each split was built from (``inputs.replay.<split>``)."""
    replay = manifest.get("inputs", {}).get("replay", {})
    first = FIRST_REPLAY_MODEL_VERSION
    return {s: str(e.get("replay_model_version", first)) for s, e in sorted(replay.items())}


__all__ = ["FIRST_REPLAY_MODEL_VERSION", "generator_major", "newest_release", "release_dirs",
           "release_number", "replay_model_versions"]
