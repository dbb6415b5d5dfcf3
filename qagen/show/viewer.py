"""``qagen show``: one episode as a page a person can browse — the scene from above, the robot's
path, what it saw at each step, and every question the corpus asks about it.

A page is ``<out>/<episode_id>/index.html`` with ``map.png`` (and ``fidelity.png`` when the
episode has interactions) beside it: no server, it opens from disk. It reads the release (the
questions), the replay folder the release was built from (the episodes ingest wrote, states,
scenes) and, where it has them, the episode source (the scene's layout, its reachable floor grid
and the recorded target masks, through :mod:`qagen.sources.base`; ALFRED has all three, a page
without them draws no floor and no recorded mask). ``show_sample`` writes an index
of N episodes spread over splits and room types. ``qagen.show.page`` draws a page;
``dump_dom``/``screenshot`` look at one in headless Chromium. Output is deterministic.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from qagen.corpus.visibility import scenes_path, states_path
from qagen.plumbing.fileio import read_parquet, write_bytes
from qagen.plumbing.schema import OOD_SPLIT
from qagen.release.configs import carried_types, config_folders
from qagen.release.stats import read_manifest, read_split, shard_paths
from qagen.sources.base import floor_grid, recorded_masks
from qagen.sources.episode import Episode
from qagen.sources.ingest import episodes_path
from qagen.sources.registry import one_source, source_of_scenes
from replay.base import SceneLayout
from replay.run import layout_of

from .page import render, room_of

STATE_COLUMNS = [
    "episode_id",
    "state_idx",
    "high_idx",
    "action",
    "x",
    "z",
    "rotation",
    "horizon",
    "visible_object_ids",
    "visible_types",
    "target_u",
    "target_v",
    "near_objects",
    "target_bbox",
]


class ShowError(ValueError):
    """An episode or input that cannot be shown, naming what is missing."""


@dataclass
class EpisodeInputs:
    """What one page is drawn from."""

    episode: Episode
    backend: str
    inventory: list[str]
    states: list[dict]
    questions: list[dict]
    layout: SceneLayout
    grid: np.ndarray  # (N, 2) reachable x, z; (0, 2) where the source records none
    masks: dict[int, list]  # low action index → the recorded run-length mask, where there is one


class Sources:
    """The release, its replay folder and the episode source, each split's tables read once.

    ``source`` (or its older spelling ``alfred``, a path there being ALFRED's): the episode source
    the replay was made from; left out, ALFRED where it knows the shown episodes' scenes."""

    def __init__(self, release: str | Path, replay: str | Path, alfred: str | Path | None = None,
                 source: object = None):
        self.release, self.replay = Path(release), Path(replay)
        self.manifest = read_manifest(self.release)
        # the configs the release carries beside its own rows (extended/): their rows are shown too
        self.configs = {folder: read_manifest(folder) for folder in config_folders(self.release).values()}
        # the release's splits with episodes (a source's own, not only ALFRED's), in its order
        self.splits = [s for s in self.manifest["splits"] if s != OOD_SPLIT]
        self.spec = one_source(source, alfred)
        self._sources: dict[frozenset[str], object] = {}
        self._index: dict[str, pa.Table] = {}

    def index(self, split: str) -> pa.Table:
        """The replay's episodes of a split: id, task path, scene, status."""
        if split not in self._index:
            p = episodes_path(self.replay, split)
            if not p.is_file():
                raise ShowError(f"{p} is missing: is {self.replay} a replay folder (run `replay` first)?")
            self._index[split] = read_parquet(p, columns=["episode_id", "task_path", "scene", "status"])
        return self._index[split]

    def resolve(self, key: str, split: str | None = None) -> tuple[str, str]:
        """(split, episode_id) of an episode id, a task path or its trial folder name."""
        hits = []
        for s in [split] if split else [s for s in self.splits if episodes_path(self.replay, s).is_file()]:
            t = self.index(s).to_pydict()
            for eid, tp, status in zip(t["episode_id"], t["task_path"], t["status"], strict=True):
                if status == "ok" and key in (eid, tp, tp.rsplit("/", 1)[-1]):
                    hits.append((s, eid))
        if not hits:
            where = split or ", ".join(self.splits)
            raise ShowError(f"episode {key!r}: not among the replayed episodes of {where} in {self.replay}")
        if len({s for s, _ in hits}) > 1:
            raise ShowError(f"episode {key!r} is in {', '.join(sorted({s for s, _ in hits}))}: pass --split")
        return hits[0]

    def source(self, scenes: set[str]):
        """The episode source for episodes of ``scenes`` (None: none at hand that knows them)."""
        key = frozenset(scenes) if self.spec is None else frozenset()
        if key not in self._sources:
            self._sources[key] = source_of_scenes(self.spec, set(scenes))
        return self._sources[key]

    def episodes(self, split: str, keep: pa.Array) -> dict[str, Episode]:
        """episode_id → the episode as ingest wrote it into the replay folder."""
        cols = ["episode_id", "status", "episode"]
        t = read_parquet(episodes_path(self.replay, split), columns=cols)
        t = t.filter(pc.is_in(t.column("episode_id"), keep))
        ok = (r for r in t.to_pylist() if r["status"] == "ok")
        return {r["episode_id"]: Episode.from_json(r["episode"]) for r in ok}

    def load(self, split: str, episode_ids: list[str]) -> dict[str, EpisodeInputs]:
        """Everything the pages of some episodes of one split are drawn from."""
        keep = pa.array(sorted(set(episode_ids)), pa.string())
        index = [r for r in self.index(split).filter(pc.is_in(self.index(split).column("episode_id"), keep))
                 .to_pylist() if r["status"] == "ok"]  # fmt: skip
        for p in (states_path(self.replay, split), scenes_path(self.replay, split)):
            if not p.is_file():
                raise ShowError(f"{p} is missing; run `replay --splits {split} --out {self.replay}` first")
        states = read_parquet(states_path(self.replay, split), columns=STATE_COLUMNS)
        states = states.filter(pc.is_in(states.column("episode_id"), keep)).sort_by(
            [("episode_id", "ascending"), ("state_idx", "ascending")]
        )
        scenes = read_parquet(
            scenes_path(self.replay, split), columns=["episode_id", "object_types", "backend"]
        )
        scenes = {
            s["episode_id"]: s for s in scenes.filter(pc.is_in(scenes.column("episode_id"), keep)).to_pylist()
        }
        by_ep: dict[str, list] = defaultdict(list)
        for s in states.to_pylist():
            by_ep[s["episode_id"]].append(s)
        q_by_ep: dict[str, list] = defaultdict(list)
        folders = [(self.release, self.manifest)]
        folders += [(f, m) for f, m in self.configs.items() if split in m["splits"]]
        for folder, m in folders:
            t = read_split(folder, split, None, m)
            for q in t.filter(pc.is_in(t.column("episode_id"), keep)).to_pylist():
                q_by_ep[q["episode_id"]].append(q)
        episodes = self.episodes(split, keep)
        src = self.source({r["scene"] for r in index})
        masks = recorded_masks(src, split, {r["task_path"] for r in index}) if src is not None else {}
        out = {}
        for r in index:
            eid = r["episode_id"]
            if not by_ep.get(eid) or eid not in scenes or eid not in episodes:
                raise ShowError(f"episode {eid} ({split}): not replayed in {self.replay}")
            ep = episodes[eid]
            grid = floor_grid(src, ep.scene) if src is not None else None
            out[eid] = EpisodeInputs(
                ep,
                scenes[eid]["backend"] or "",
                list(scenes[eid]["object_types"] or []),
                by_ep[eid],
                sorted(q_by_ep[eid], key=lambda q: q["question_id"]),
                layout_of(src, ep.scene) if src is not None else SceneLayout(ep.scene, (), {}),
                np.zeros((0, 2)) if grid is None else grid,
                masks.get(r["task_path"], {}),
            )
        missing = sorted(set(episode_ids) - set(out))
        if missing:
            raise ShowError(
                f"episodes not among the replayed {split} episodes of {self.replay}: {missing[:5]}"
            )
        return out


def write_page(inp: EpisodeInputs, out: str | Path) -> dict:
    """``<out>/<episode_id>/index.html`` and its images; returns the page's index entry."""
    text, files, entry = render(inp)
    d = Path(out) / inp.episode.episode_id
    for name, data in sorted(files.items()):
        write_bytes(d / name, data)
    if "fidelity.png" not in files:  # left by an earlier run of a different release or replay
        (d / "fidelity.png").unlink(missing_ok=True)
    write_bytes(d / "index.html", text.encode())
    return entry


def show_episode(
    key: str,
    release: str | Path,
    replay: str | Path,
    out: str | Path,
    split: str | None = None,
    alfred: str | Path | None = None,
    source: object = None,
) -> Path:
    """One episode's page (``key``: episode id, task path or trial folder); returns its path."""
    src = Sources(release, replay, alfred, source)
    split, eid = src.resolve(key, split)
    with carried_types(release):  # the order and kinds of the types of its configs' rows too
        write_page(src.load(split, [eid])[eid], out)
    return Path(out) / eid / "index.html"


def sample_episodes(src: Sources, n: int, seed: int) -> list[tuple[str, str]]:
    """``n`` (split, episode_id) of the release, taken in turn from each (split, room type) in a
    seeded order, so every split and room type is shown while there are episodes of it left
    (splits the replay folder lacks are left out)."""
    strata: dict[tuple[str, str], list[str]] = {}
    for split in src.splits:
        paths = shard_paths(src.release, split, src.manifest)
        if not paths or not episodes_path(src.replay, split).is_file():
            continue  # a split the release or the replay lacks
        ok = set(
            pc.filter(
                src.index(split).column("episode_id"), pc.equal(src.index(split).column("status"), "ok")
            ).to_pylist()
        )
        t = read_split(src.release, split, ["episode_id", "scene"], src.manifest).group_by(
            ["episode_id", "scene"]).aggregate([])
        pairs = set(zip(t.column("episode_id").to_pylist(), t.column("scene").to_pylist(), strict=True))
        for eid, scene in sorted(pairs):
            if eid in ok:
                strata.setdefault((split, room_of(scene)), []).append(eid)
    rng = np.random.default_rng(seed)
    queues = {k: [v[i] for i in rng.permutation(len(v))] for k, v in sorted(strata.items())}
    picked: list[tuple[str, str]] = []
    while len(picked) < n and any(queues.values()):
        for (split, _), q in queues.items():
            if q and len(picked) < n:
                picked.append((split, q.pop(0)))
    return picked


def show_sample(
    release: str | Path,
    replay: str | Path,
    out: str | Path,
    n: int = 50,
    seed: int = 0,
    alfred: str | Path | None = None,
    progress: bool = True,
    source: object = None,
) -> Path:
    """Pages of ``n`` sampled episodes and ``<out>/index.html`` linking to them."""
    from tqdm.auto import tqdm

    from .fragments import esc, fill_template, index_rows

    src = Sources(release, replay, alfred, source)
    picked = sample_episodes(src, n, seed)
    if not picked:
        raise ShowError(f"no episode of {release} is replayed in {replay}")
    entries = []
    bar = tqdm(total=len(picked), desc="show", unit="page", disable=not progress)
    with carried_types(release), bar:
        for split in src.splits:
            ids = sorted(e for s, e in picked if s == split)
            if ids:
                inputs = src.load(split, ids)
                for eid in ids:
                    entries.append(write_page(inputs[eid], out))
                    bar.update()
    page = fill_template(
        "show_index.html", n=len(entries), seed=seed, release=esc(release), rows=index_rows(entries)
    )
    write_bytes(Path(out) / "index.html", page.encode())
    return Path(out) / "index.html"


# -- looking at a page in headless Chromium ---------------------------------------------------------

BROWSER_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--virtual-time-budget=5000",
)


def find_browser() -> str | None:
    """Chromium (Debian's ``chromium``) or Chrome on PATH."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _browse(page: str | Path, *args: str, fragment: str = "", timeout: float = 120) -> str:
    browser = find_browser()
    if browser is None:
        raise ShowError("no Chromium on PATH (Debian: apt-get install -y chromium)")
    # a fresh profile each time: nothing carries over from an earlier run
    with tempfile.TemporaryDirectory(prefix="qagen-chromium-") as profile:
        r = subprocess.run(
            [
                browser,
                *BROWSER_FLAGS,
                f"--user-data-dir={profile}",
                *args,
                Path(page).resolve().as_uri() + fragment,
            ],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
    if r.returncode != 0:
        raise ShowError(f"{browser} failed on {page} (exit {r.returncode}): {r.stderr[-2000:]}")
    return r.stdout


def dump_dom(page: str | Path, fragment: str = "") -> str:
    """The page's DOM after its scripts ran and its images loaded (``fragment``: e.g. "#step=12")."""
    return _browse(page, "--dump-dom", fragment=fragment)


def screenshot(
    page: str | Path, png: str | Path, size: tuple[int, int] = (1400, 1000), fragment: str = ""
) -> Path:
    """A PNG of the page as headless Chromium shows it in a ``size`` window."""
    png = Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="qagen-shot-") as d:
        shot = Path(d) / "shot.png"
        _browse(page, f"--window-size={size[0]},{size[1]}", f"--screenshot={shot}", fragment=fragment)
        if not shot.is_file():
            raise ShowError(f"{find_browser()} wrote no screenshot of {page}")
        write_bytes(png, shot.read_bytes())
    return png
