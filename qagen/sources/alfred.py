"""Locate and stream ALFRED json_2.1.0 data: the ``alfred`` episode source (``qagen.sources.base``).

ALFRED comes either as the per-split archives (``json_2.1.0_<split>.tar.zst`` plus
``layouts_splits.tar.zst``, as in ``../shared/alfred``) or as an unpacked tree holding
``data/json_2.1.0/<split>/...`` and ``gen/layouts``. Both are read the same way: archives
are streamed member by member, never unpacked to disk.
"""

from __future__ import annotations

import hashlib
import io
import os
import tarfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson
import zstandard

from qagen.plumbing.errors import ALFRED_SPLITS as SPLITS
from qagen.plumbing.errors import QA_SPLITS

from .base import Layout, SourceNotFound, Unreadable
from .episode import Episode, EpisodeError, parse_episode

# zstd --long=27 was used to pack the archives; the reader must allow that window.
_ZSTD_WINDOW = 2**27


class AlfredNotFound(SourceNotFound):
    """No ALFRED data where we looked."""


def default_alfred_path() -> Path:
    """``ALFRED_DATA`` if set, else ``../shared/alfred`` beside the checkout when present."""
    env = os.environ.get("ALFRED_DATA")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parents[2]  # the checkout: qagen/sources/alfred.py
    for cand in (here.parent / "shared" / "alfred", Path.cwd().parent / "shared" / "alfred"):
        if cand.exists():
            return cand
    raise AlfredNotFound(
        "ALFRED data not found: set ALFRED_DATA to a folder of the json_2.1.0 archives "
        "(or an unpacked data/json_2.1.0 tree), or pass --alfred PATH"
    )


@dataclass(frozen=True)
class RawTrajectory:
    """One traj_data.json as bytes, with where it came from."""

    split: str
    task_path: str  # "<task>/<trial>" as in oct21.json; "<trial>" on test splits
    source: str  # archive member or file path, for error messages
    data: bytes


def stream_tar_zst(path: Path) -> Iterator[tuple[tarfile.TarInfo, Callable[[], bytes]]]:
    """(member, read) for each file of the archive; ``read()`` gives its bytes until the
    next member is taken (the stream moves on: a member not read is skipped)."""
    dctx = zstandard.ZstdDecompressor(max_window_size=_ZSTD_WINDOW)
    with open(path, "rb") as fh, dctx.stream_reader(fh) as reader:
        with tarfile.open(fileobj=reader, mode="r|") as tar:
            for member in tar:
                if member.isfile():
                    yield member, tar.extractfile(member).read


class AlfredSource:
    """A handle on one ALFRED location: archives folder or unpacked tree. As an episode source
    (:class:`~qagen.sources.base.EpisodeSource`) its splits are ALFRED's three with a plan, its
    episodes are :func:`~qagen.sources.episode.parse_episode` of each ``traj_data.json`` and a
    scene's layout is ``gen/layouts``; :meth:`iter_split` gives the raw files."""

    name = "alfred"

    def __init__(self, path: str | os.PathLike | None = None):
        self.path = Path(path) if path is not None else default_alfred_path()
        if not self.path.exists():
            raise AlfredNotFound(f"ALFRED path does not exist: {self.path}")
        self.kind = "archives" if any(self.path.glob("json_2.1.0_*.tar.zst")) else "tree"
        if self.kind == "tree" and not (self.path / "data" / "json_2.1.0").is_dir():
            raise AlfredNotFound(
                f"{self.path}: neither json_2.1.0_<split>.tar.zst archives nor data/json_2.1.0/ found"
            )
        self._layouts: dict[str, bytes] | None = None
        self._grids: dict[str, Any] | None = None
        self.spec = f"{self.name}:{self.path}"

    # -- as an episode source ----------------------------------------------------------
    def splits(self) -> tuple[str, ...]:
        return QA_SPLITS

    def episodes(self, split: str, part: int = 0, parts: int = 1) -> Iterator[Episode | Unreadable]:
        for raw in self.iter_split(split, part, parts):
            yield self.parse(raw)

    @staticmethod
    def parse(raw: RawTrajectory) -> Episode | Unreadable:
        """One trajectory's Episode, or why it cannot be one."""
        try:
            return parse_episode(raw.data, raw.split, raw.task_path, raw.source)
        except EpisodeError as e:
            return Unreadable(raw.task_path.rsplit("/", 1)[-1], raw.split, raw.task_path, raw.source,
                              e.reason)

    def scene_layout(self, scene: str) -> Layout:
        return Layout(tuple(self.scene_objects(scene)), self.scene_openable(scene))

    # -- identity -----------------------------------------------------------------
    def checksums(self, splits: tuple[str, ...] | list[str] | None = None) -> dict[str, str]:
        """sha256 of each input archive used (archives) or of the sorted file list (tree)."""
        out: dict[str, str] = {}
        if self.kind == "archives":
            names = [f"json_2.1.0_{s}.tar.zst" for s in (splits or SPLITS)] + ["layouts_splits.tar.zst"]
            for name in names:
                p = self.path / name
                if p.exists():
                    out[name] = _sha256_file(p)
        else:
            for s in splits or SPLITS:
                d = self.path / "data" / "json_2.1.0" / s
                if d.is_dir():
                    h = hashlib.sha256()
                    for f in sorted(d.rglob("traj_data.json")):
                        st = f.stat()
                        h.update(f"{f.relative_to(d)}:{st.st_size}\n".encode())
                    out[f"data/json_2.1.0/{s}"] = "tree:" + h.hexdigest()
        return out

    # -- trajectories ---------------------------------------------------------------
    def iter_split(self, split: str, part: int = 0, parts: int = 1) -> Iterator[RawTrajectory]:
        """Every traj_data.json of a split, in archive (or sorted file) order; with ``parts``,
        only every ``parts``-th one from the ``part``-th on (the others are skipped unread).

        Archives are not guaranteed sorted and holding a whole split's bytes to sort them
        would cost gigabytes, so callers that need an order sort what they keep (ingest does).
        """
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
        if not 0 <= part < parts:
            raise ValueError(f"part {part} of {parts}: expected 0 <= part < parts")
        if self.kind == "archives":
            archive = self.path / f"json_2.1.0_{split}.tar.zst"
            if not archive.exists():
                raise AlfredNotFound(f"{archive} is missing")
            prefix = f"data/json_2.1.0/{split}/"
            i = -1
            for member, read in stream_tar_zst(archive):
                name = member.name.lstrip("./")
                if not name.endswith("traj_data.json") or not name.startswith(prefix):
                    continue
                i += 1
                if i % parts == part:
                    rel = name[len(prefix) : -len("/traj_data.json")]
                    yield RawTrajectory(split, rel, f"{archive.name}:{name}", read())
        else:
            d = self.path / "data" / "json_2.1.0" / split
            if not d.is_dir():
                raise AlfredNotFound(f"{d} is missing")
            for f in sorted(d.rglob("traj_data.json"))[part::parts]:
                rel = str(f.parent.relative_to(d))
                yield RawTrajectory(split, rel, str(f), f.read_bytes())

    # -- layouts and splits -------------------------------------------------------------
    def _layout_files(self) -> dict[str, bytes]:
        if self._layouts is None:
            files: dict[str, bytes] = {}
            archive = self.path / "layouts_splits.tar.zst"
            if self.kind == "archives" and archive.exists():
                for member, read in stream_tar_zst(archive):
                    name = member.name.lstrip("./")
                    if name.endswith(".json"):
                        files[name] = read()
            else:
                for sub in ("gen/layouts", "data/splits"):
                    for f in sorted((self.path / sub).glob("*.json")):
                        files[f"{sub}/{f.name}"] = f.read_bytes()
            self._layouts = files
        return self._layouts

    def scene_objects(self, scene: str) -> list[str]:
        """Object types of ``gen/layouts/<scene>-objects.json`` ([] when the file is absent)."""
        data = self._layout_files().get(f"gen/layouts/{scene}-objects.json")
        return list(orjson.loads(data)) if data else []

    def scene_openable(self, scene: str) -> dict[str, list[float]]:
        """objectId → [x, z, rotation, horizon] of ``gen/layouts/<scene>-openable.json``."""
        data = self._layout_files().get(f"gen/layouts/{scene}-openable.json")
        return dict(orjson.loads(data)) if data else {}

    def floor_grid(self, scene: str) -> Any:
        """The scene's reachable ``x, z`` (``gen/layouts/<scene>-layout.npy``), None when absent."""
        if self._grids is None:
            import numpy as np

            archive = self.path / "layouts_splits.tar.zst"
            if self.kind == "archives" and archive.exists():
                files = ((m.name, read()) for m, read in stream_tar_zst(archive)
                         if m.name.endswith("-layout.npy"))
            else:
                tree = sorted((self.path / "gen/layouts").glob("*-layout.npy"))
                files = ((f.name, f.read_bytes()) for f in tree)
            self._grids = {name.rsplit("/", 1)[-1].removesuffix("-layout.npy"):
                           np.load(io.BytesIO(data), allow_pickle=False)[:, :2] for name, data in files}
        return self._grids.get(scene)

    def recorded_masks(self, split: str, task_paths: set[str]) -> dict[str, dict[int, Any]]:
        """task path → {low action index: the mask ALFRED recorded}, streaming the split once and
        stopping when every one asked for is found."""
        out: dict[str, dict[int, Any]] = {}
        for raw in self.iter_split(split):
            if raw.task_path in task_paths:
                lows = orjson.loads(raw.data)["plan"]["low_actions"]
                args = [(la.get("discrete_action") or {}).get("args") for la in lows]
                out[raw.task_path] = {k: a["mask"] for k, a in enumerate(args)
                                      if isinstance(a, dict) and a.get("mask")}
                if len(out) == len(task_paths):
                    break
        return out

    def official_splits(self) -> dict[str, list[dict]]:
        data = self._layout_files().get("data/splits/oct21.json")
        if data is None:
            raise AlfredNotFound(f"{self.path}: data/splits/oct21.json not found")
        return orjson.loads(data)


def _sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


__all__ = [
    "AlfredNotFound",
    "AlfredSource",
    "QA_SPLITS",
    "RawTrajectory",
    "SPLITS",
    "default_alfred_path",
    "sha256_bytes",
    "stream_tar_zst",
]
