"""The releases of the corpus: ``releases/v<N>/`` folders, each a release with its manifest.

The newest release is the one with the highest N, and only it is expected to rebuild byte for
byte from the code at hand; an older one is reproduced by checking out the commit that made it
(README, "Releases and versions"). Folders that are not ``v<N>`` (``v2.tmp`` while ``make
release`` writes it, ``v02``, notes) or that hold no ``manifest.json`` are not releases.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path
from typing import Any

from .errors import DataError
from .fileio import read_json, write_bytes, write_json

_NAME = re.compile(r"^v([1-9][0-9]*)$")
# Manifests written before the build recorded the replay model's version (releases/v1) were
# made with the first geometry model.
FIRST_REPLAY_MODEL_VERSION = "1"
# What a build writes beside its manifest: the rules it asked by (per-type caps, the row
# columns, the object-state and object-negative rules), which ``validate`` and the card read.
RULES_FILE = "rules.json"
RULE_KEYS = {"own_caps": dict, "columns": list, "objects": dict}
RULES_TABLE = Path(__file__).resolve().parents[1] / "data" / "release_rules.json"
# Beside the releases: every file of every committed release, by sha256 (``sha256sum -c``).
SUMS_FILE = "SHA256SUMS"
# A release may carry more configs than its nine types, each a release-shaped folder of its own
# (``<release>/extended/``: manifest with ``"config": "extended"``, shards, priors, episodes config);
# the release's manifest names each under this key with the sha256 of the config's manifest.
CONFIGS_KEY = "configs"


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


def release_rules(release: str | Path, manifest: dict[str, Any] | None = None) -> dict[str, Any]:
    """The rules ``release`` was built with (:data:`RULE_KEYS`): its own ``rules.json``, or, for a
    release made before a build wrote one, the entry of the frozen table
    ``qagen/data/release_rules.json`` for its manifest's ``generator_version``. Raises
    :class:`~qagen.plumbing.errors.DataError` naming the file and field when neither has them."""
    release = Path(release)
    path = release / RULES_FILE
    if path.is_file():
        return _checked(read_json(path), path)
    if manifest is None:
        manifest = read_json(release / "manifest.json")
    version = str(manifest.get("generator_version"))
    table = read_json(RULES_TABLE)["generators"]
    if version not in table:
        raise DataError(f"{path}: missing, and {RULES_TABLE.name} has no rules of generator {version!r} "
                        f"(it holds {', '.join(sorted(table))}): rebuild the release with `qagen build`")
    return _checked(table[version], RULES_TABLE, f"generators/{version}/")


def cap_of(rules: dict[str, Any], max_per_type: int, qtype: str) -> int:
    """How many questions of ``qtype`` an episode of a release with these rules may hold."""
    own = rules["own_caps"].get(qtype)
    return max_per_type if own is None else min(max_per_type, own)


def _checked(rules: Any, path: Path, where: str = "") -> dict[str, Any]:
    for key, kind in RULE_KEYS.items():
        if not isinstance(rules, dict) or not isinstance(rules.get(key), kind):
            raise DataError(f"{path}: {where}{key}: missing or not a JSON {kind.__name__}")
    return rules


def sums_of(release: str | Path, base: str | Path | None = None) -> dict[str, str]:
    """sha256 of every file of ``release``, by its path relative to ``base`` (default: the release's
    parent, ``v4/README.md``), in path order: the lines :data:`SUMS_FILE` holds for it."""
    release = Path(release)
    base = release.parent if base is None else Path(base)
    files = sorted(p for p in release.rglob("*") if p.is_file())
    return {p.relative_to(base).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in files}


def _sums_base(release: Path) -> Path | None:
    """The folder whose :data:`SUMS_FILE` would record ``release``: its parent (``releases/`` for
    ``releases/v6``), or for a config folder inside a release (``releases/v6/extended``) its
    grandparent."""
    for base in (release.parent, release.parent.parent):
        if (base / SUMS_FILE).is_file():
            return base
    return None


def recorded_sums(root: str | Path) -> dict[str, str]:
    """The sha256 per file that ``<root>/SHA256SUMS`` records (``sha256sum`` format)."""
    path = Path(root) / SUMS_FILE
    out = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        digest, sep, name = line.partition("  ")
        if not sep or len(digest) != 64:
            raise DataError(f"{path}: line {n}: not '<sha256>  <path>'")
        out[name] = digest
    return out


def sum_problems(release: str | Path) -> tuple[int, list[str]] | None:
    """How many files the ``SHA256SUMS`` beside ``release`` records for it, and how the release's
    files differ from that record: a file changed, missing or added (None when it records
    nothing of this release)."""
    release = Path(release)
    base = _sums_base(release)
    if base is None:
        return None
    prefix = release.resolve().relative_to(base.resolve()).as_posix() + "/"
    want = {k: v for k, v in recorded_sums(base).items() if k.startswith(prefix)}
    if not want:
        return None
    have = sums_of(release, base)
    where = base / SUMS_FILE
    return len(want), ([f"{k}: sha256 differs from {where}" for k in sorted(want)
                        if k in have and have[k] != want[k]]
                       + [f"{k}: missing (recorded in {where})" for k in sorted(set(want) - set(have))]
                       + [f"{k}: not recorded in {where}" for k in sorted(set(have) - set(want))])


def record_sums(release: str | Path) -> Path:
    """Append the sha256 of every file of a newly made ``release`` to the ``SHA256SUMS`` beside it;
    a release it already lists is refused (a release, once made, keeps its files)."""
    release = Path(release)
    path = release.parent / SUMS_FILE
    recorded = recorded_sums(release.parent) if path.is_file() else {}
    if any(k.startswith(release.name + "/") for k in recorded):
        raise DataError(f"{path}: already records {release.name}; a made release is not remade in place")
    lines = [f"{v}  {k}" for k, v in {**recorded, **sums_of(release)}.items()]
    write_bytes(path, ("\n".join(lines) + "\n").encode())
    return path


def named_configs(manifest: dict[str, Any]) -> dict[str, dict[str, str]]:
    """The configs beyond the nine types that a release's manifest names: name → ``{"path":
    "<name>/manifest.json", "sha256": ...}`` ({} for a release of the nine types alone)."""
    return dict(manifest.get(CONFIGS_KEY) or {})


def record_config(release: str | Path, name: str) -> dict[str, Any]:
    """Name the config folder ``<release>/<name>/`` (its manifest written) in ``release``'s
    manifest, with its manifest's sha256, so that validate and the release's readers find it;
    return the updated manifest. A folder whose own manifest names a config is refused."""
    release = Path(release)
    path, sub = release / "manifest.json", release / name / "manifest.json"
    manifest = read_json(path)
    if manifest.get("config") is not None:
        raise DataError(f"{path}: config: {manifest['config']!r}; only a release of the nine types "
                        f"carries other configs")
    entry = {"path": f"{name}/manifest.json", "sha256": hashlib.sha256(sub.read_bytes()).hexdigest()}
    manifest[CONFIGS_KEY] = {**named_configs(manifest), name: entry}
    write_json(path, manifest)
    return manifest


def replay_model_versions(manifest: dict[str, Any]) -> dict[str, str]:
    """The replay model version each split was built from (``inputs.replay.<split>``)."""
    replay = manifest.get("inputs", {}).get("replay", {})
    first = FIRST_REPLAY_MODEL_VERSION
    return {s: str(e.get("replay_model_version", first)) for s, e in sorted(replay.items())}


__all__ = ["CONFIGS_KEY", "FIRST_REPLAY_MODEL_VERSION", "RULES_FILE", "RULES_TABLE", "RULE_KEYS", "SUMS_FILE",
           "cap_of", "named_configs", "newest_release", "record_config", "record_sums", "recorded_sums",
           "release_dirs", "release_number", "release_rules", "replay_model_versions", "sum_problems",
           "sums_of"]
