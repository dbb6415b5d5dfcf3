"""``<release>/aliases.json``: the words that count as naming each object type in a summary, the
table Table 2 of ``qagen score`` (:func:`qagen.evaluate.score.error_overlap`) reads, shipped with
the release so that Table 2 can be reproduced from the release alone.

The words are :func:`qagen.plumbing.text.type_words` of every AI2-THOR type the code knows and of
every type a row of the release (or a config it carries) names in ``objects``; a summary names a
type when one of its words occurs as whole words, a plural allowed
(:func:`qagen.release.holdout.summary_mentions`). ``qagen score`` reads the release's file when
it has one (a config folder: its parent's), else the code's table (releases before the file).
"""

from __future__ import annotations

import os
from pathlib import Path

from qagen.plumbing.errors import DataError
from qagen.plumbing.fileio import read_json, write_json
from qagen.plumbing.text import THOR_TYPES, type_words
from qagen.release.configs import config_folders, config_of
from qagen.release.stats import read_manifest, read_split, release_splits

ALIASES_FILE = "aliases.json"
RULE = ("a summary names an object type when one of its words occurs in it as whole words "
        "(lower case, a plural 's' / 'es' allowed)")


def named_types(release: str | os.PathLike) -> set[str]:
    """Every type the ``objects`` column of the release's rows and its configs' rows names."""
    out: set[str] = set()
    for folder in [Path(release), *config_folders(release).values()]:
        m = read_manifest(folder)
        for split in release_splits(folder, m):
            for objs in read_split(folder, split, ["objects"], m).column("objects").to_pylist():
                out.update(objs or ())
    return out


def aliases_table(release: str | os.PathLike) -> dict[str, list[str]]:
    return {t: type_words(t) for t in sorted(set(THOR_TYPES) | named_types(release))}


def write_aliases(release: str | os.PathLike) -> Path:
    """Write ``<release>/aliases.json`` (sorted keys: the same release, the same bytes); its path."""
    path = Path(release) / ALIASES_FILE
    write_json(path, {"rule": RULE, "types": aliases_table(release)})
    return path


def read_aliases(release: str | os.PathLike) -> dict[str, list[str]] | None:
    """type → words from the release's ``aliases.json`` (a config folder: its parent's), None when
    the release ships none."""
    release = Path(release)
    candidates = [release / ALIASES_FILE]
    if config_of(release) is not None:
        candidates.append(release.parent / ALIASES_FILE)
    for path in candidates:
        if path.is_file():
            try:
                types = read_json(path)["types"]
            except (ValueError, KeyError, TypeError) as e:
                raise DataError(f"{path}: not an aliases table ({e}); remake it with "
                                "qagen.evaluate.aliases.write_aliases") from e
            if not isinstance(types, dict) or not all(isinstance(w, list) for w in types.values()):
                raise DataError(f"{path}: types: expected an object of word lists")
            return {t: [str(x) for x in w] for t, w in types.items()}
    return None


__all__ = ["ALIASES_FILE", "aliases_table", "read_aliases", "named_types", "write_aliases"]
