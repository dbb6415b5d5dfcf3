"""Per-frame features, pluggable: ``precomputed`` tensors, ``symbolic`` replay states, ``blind``.

Every source returns, for one episode, a float32 array ``[T, C, H, W]`` with ``1 <= T <=
max_frames``; the bridge network adapts to any ``C, H, W``.

- ``precomputed``: one file per episode under a features folder, either
  ``<dir>/<split>/<episode_id>.pt`` (or ``.npy``) holding ``[T, C, H, W]`` or ``[T, C]``
  (``scripts/clip_features.py`` writes this: CLIP RN50 last conv maps, 2048×7×7), or ALFRED's
  own ``<dir>/<split>/<task_path>/feat_conv.pt`` (ResNet-18, 512×7×7, one per image).
  ``.pt`` files are read with ``torch.load(weights_only=True)``: a tensor, or a dict with a
  ``"features"`` tensor.
- ``symbolic``: from ``<replay>/states/<split>.parquet``, per state the multi-hot of its
  ``visible_types``, the one-hot of its ``action`` and, when ``<replay>/episodes`` exists, the
  multi-hot of that action's targets (``qagen/train/targets.py``), as a 1×1 "frame"; the
  vocabularies are the train split's, sorted. Perfect perception: an upper baseline.
- ``blind``: one all-zero frame of the base kind's shape, identical for every episode, so
  the model sees only the question (the paper's vision ablation).
- ``scene``: one 1×1 frame per episode holding only *where* it happened: the one-hot of its
  room type (``scene_num // 100``) and the one-hot of its scene (train vocabularies, so a
  valid_unseen scene has only its room type), read from the release's ``scene`` column.
  Nothing of the episode: what this arm answers, the place alone answers.
- ``symbolic_tokens``: the symbolic frames' content written as words instead of multi-hots,
  embedded with the T5's own word embeddings (the question's): in state order, each type the
  first time it is visible and each action target when the targets change ("go to
  countertop", "pick up cloth", "put into sink basin"), comma-separated, at most
  ``max_frame_tokens`` words. A representation chosen for symbolic frames (a 1×1 multi-hot of
  ~600 channels through the paper's bridge, made for 7×7 image maps, is learnt far slower):
  "was there a drawer?" becomes a match between two identical embeddings. The same
  information as ``symbolic``, still perfect perception. Its "frames" are a text, which the
  collator tokenizes; the model embeds them in place of the bridge. Two options, off by default,
  add what the extended question types ask: ``instances`` writes each object instance at its
  first sight, numbered within its type ("apple 1", "apple 2"), from the states'
  ``visible_object_ids``; ``plan_steps`` writes a heat, cool or clean plan step's words ("heat
  apple"), which no low action says.

Frame selection: one frame per state (or per stored feature) when there are at most
``max_frames``; otherwise the sequence is cut into ``max_frames`` contiguous windows of
near-equal length (boundaries ``linspace(0, T, max_frames + 1)``), and each window gives
one frame: its element-wise max (``pool="max"``, the default for symbolic, so no object
seen is lost) or its first element (``pool="pick"``, the default for image features).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import torch

from qagen.plumbing.rooms import room_type
from qagen.sources.replay_tables import states_path

from .data import shard_paths
from .feature_base import FeatureMissing, FeatureSource, read_states, select_frames
from .symbolic_text import SymbolicTokenFeatures
from .targets import episodes_path, read_targets

# ---------------------------------------------------------------- symbolic


def symbolic_vocab(states: dict[str, tuple[list[str], list[list[str]]]]) -> dict[str, list[str]]:
    types: set[str] = set()
    actions: set[str] = set()
    for acts, vis in states.values():
        actions.update(acts)
        for v in vis:
            types.update(v)
    return {"types": sorted(types), "actions": sorted(actions)}


def target_vocab(targets: dict[str, list[list[str]]]) -> list[str]:
    return sorted({t for per_state in targets.values() for ts in per_state for t in ts})


class SymbolicFeatures(FeatureSource):
    kind = "symbolic"

    def __init__(self, replay: str | Path, vocab: dict[str, list[str]], max_frames: int, pool: str):
        self.replay = Path(replay)
        # "targets" is absent from checkpoints made before the target block existed.
        self.vocab = {k: list(vocab.get(k, ())) for k in ("types", "actions", "targets")}
        self._type_idx = {t: i for i, t in enumerate(self.vocab["types"])}
        n_types = len(self.vocab["types"])
        self._act_idx = {a: n_types + i for i, a in enumerate(self.vocab["actions"])}
        n = n_types + len(self.vocab["actions"])
        self._tgt_idx = {t: n + i for i, t in enumerate(self.vocab["targets"])}
        self.shape = (n + len(self.vocab["targets"]), 1, 1)
        self.max_frames, self.pool = max_frames, pool
        self._states: dict[str, dict[str, tuple[list[str], list[list[str]]]]] = {}
        self._targets: dict[str, dict[str, list[list[str]]]] = {}

    @classmethod
    def from_train(cls, replay: str | Path, max_frames: int, pool: str) -> SymbolicFeatures:
        states = read_states(replay, "train")
        vocab = symbolic_vocab(states)
        targets = read_targets(replay, "train") if episodes_path(replay, "train").exists() else None
        if targets is not None:  # without the episodes table: visibility + action only
            vocab["targets"] = target_vocab(targets)
        src = cls(replay, vocab, max_frames, pool)
        src._states["train"] = states
        if targets is not None:
            src._targets["train"] = targets
        return src

    def _split_targets(self, split: str) -> dict[str, list[list[str]]]:
        if split not in self._targets:
            self._targets[split] = read_targets(self.replay, split)
        return self._targets[split]

    def _split(self, split: str):
        if split not in self._states:
            self._states[split] = read_states(self.replay, split)
        return self._states[split]

    def episodes(self, split: str) -> set[str]:
        return set(self._split(split))

    def frames(self, split: str, episode_id: str, task_path: str = "") -> np.ndarray:
        states = self._split(split)
        if episode_id not in states:
            raise FeatureMissing(f"{states_path(self.replay, split)}: no states for episode {episode_id}")
        acts, vis = states[episode_id]
        x = np.zeros((len(acts), self.shape[0]), dtype=np.float32)
        for k, (a, v) in enumerate(zip(acts, vis, strict=True)):
            # Types or actions unseen in train have no channel: the model could not have learnt them.
            x[k, [self._type_idx[t] for t in v if t in self._type_idx]] = 1.0
            if a in self._act_idx:
                x[k, self._act_idx[a]] = 1.0
        if self._tgt_idx:
            per_state = self._split_targets(split).get(episode_id)
            if per_state is None or len(per_state) != len(acts):
                raise FeatureMissing(
                    f"{episodes_path(self.replay, split)}: episode {episode_id} has "
                    f"{'no low actions' if per_state is None else f'{len(per_state)} targets'} "
                    f"for {len(acts)} states"
                )
            for k, ts in enumerate(per_state):
                x[k, [self._tgt_idx[t] for t in ts if t in self._tgt_idx]] = 1.0
        return select_frames(x, self.max_frames, self.pool)[:, :, None, None]

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "vocab": self.vocab}


# ---------------------------------------------------------------- symbolic tokens



def _load_array(path: Path) -> np.ndarray:
    if path.suffix == ".npy":
        arr = np.load(path, allow_pickle=False)
    else:
        obj = torch.load(path, map_location="cpu", weights_only=True)
        if isinstance(obj, dict):
            if "features" not in obj:
                raise ValueError(f"{path}: dict without a 'features' tensor")
            obj = obj["features"]
        if not isinstance(obj, torch.Tensor):
            raise ValueError(f"{path}: expected a tensor, got {type(obj).__name__}")
        arr = obj.float().numpy()
    arr = np.asarray(arr, dtype=np.float32)
    if arr.ndim == 2:
        arr = arr[:, :, None, None]
    if arr.ndim != 4:
        raise ValueError(f"{path}: features must be [T, C, H, W] or [T, C], got shape {list(arr.shape)}")
    return arr


class PrecomputedFeatures(FeatureSource):
    kind = "precomputed"

    def __init__(self, root: str | Path, max_frames: int, pool: str, shape: Iterable[int] | None = None):
        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"{self.root}: features folder not found (pass --features-dir)")
        self.max_frames, self.pool = max_frames, pool
        self.shape = tuple(shape) if shape is not None else None  # type: ignore[assignment]

    def path(self, split: str, episode_id: str, task_path: str = "") -> Path:
        for cand in (
            self.root / split / f"{episode_id}.pt",
            self.root / split / f"{episode_id}.npy",
            self.root / split / task_path / "feat_conv.pt" if task_path else None,
        ):
            if cand is not None and cand.exists():
                return cand
        raise FeatureMissing(f"{self.root / split}: no features for episode {episode_id}")

    def infer_shape(self, split: str, episodes: Iterable[tuple[str, str]]) -> tuple[int, int, int]:
        """The shape of the first episode that has features (all others must match it)."""
        for episode_id, task_path in episodes:
            try:
                self.shape = tuple(_load_array(self.path(split, episode_id, task_path)).shape[1:])
                return self.shape
            except FeatureMissing:
                continue
        raise FeatureMissing(f"{self.root / split}: no episode of the split has features")

    def check(self, split: str, episode_id: str, task_path: str = "") -> None:
        self.path(split, episode_id, task_path)

    def frames(self, split: str, episode_id: str, task_path: str = "") -> np.ndarray:
        path = self.path(split, episode_id, task_path)
        arr = _load_array(path)
        if self.shape is not None and tuple(arr.shape[1:]) != tuple(self.shape):
            raise ValueError(f"{path}: frame shape {list(arr.shape[1:])}, expected {list(self.shape)}")
        return select_frames(arr, self.max_frames, self.pool)


# ---------------------------------------------------------------- blind


class BlindFeatures(FeatureSource):
    kind = "blind"

    def __init__(self, shape: Iterable[int], base: dict[str, Any] | None = None):
        self.shape = tuple(int(s) for s in shape)  # type: ignore[assignment]
        self.base = base or {}
        self._zero = np.zeros((1, *self.shape), dtype=np.float32)

    def frames(self, split: str, episode_id: str, task_path: str = "") -> np.ndarray:
        return self._zero

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "base": self.base}


# ---------------------------------------------------------------- scene


def read_scenes(release: str | Path, split: str) -> dict[str, str]:
    """episode_id → scene, from the split's shards (rows without an episode are left out)."""
    from qagen.release.stats import annotation_paths, read_split

    paths = shard_paths(release, split)
    for path in paths:  # the scene: in the question rows, or from generator 7 in the annotations
        if not path.exists():
            raise FileNotFoundError(f"{path}: shard listed in the manifest is missing")
        have = set(pq.read_schema(path).names).union(*(pq.read_schema(a).names for a in
                                                        annotation_paths(release, split)[:1]))
        if not {"episode_id", "scene"} <= have:
            raise ValueError(f"{path}: columns 'episode_id' and 'scene' needed for scene features")
    if not paths:
        return {}
    d = read_split(release, split, ["episode_id", "scene"]).to_pydict()
    return {e: s for e, s in zip(d["episode_id"], d["scene"], strict=True) if e}


class SceneFeatures(FeatureSource):
    kind = "scene"

    def __init__(self, release: str | Path, vocab: dict[str, list]):
        self.release = Path(release)
        self.vocab = {"rooms": [int(r) for r in vocab["rooms"]], "scenes": list(vocab["scenes"])}
        n_rooms = len(self.vocab["rooms"])
        self._room_idx = {r: i for i, r in enumerate(self.vocab["rooms"])}
        self._scene_idx = {s: n_rooms + i for i, s in enumerate(self.vocab["scenes"])}
        self.shape = (n_rooms + len(self.vocab["scenes"]), 1, 1)
        self._scenes: dict[str, dict[str, str]] = {}

    @classmethod
    def from_train(cls, release: str | Path) -> SceneFeatures:
        scenes = read_scenes(release, "train")
        if not scenes:
            raise ValueError(f"{release}: the train split has no episode rows to take scenes from")
        names = sorted(set(scenes.values()))
        vocab = {"rooms": sorted({room_type(s) for s in names}), "scenes": names}
        src = cls(release, vocab)
        src._scenes["train"] = scenes
        return src

    def scene_of(self, split: str, episode_id: str) -> str:
        if split not in self._scenes:
            self._scenes[split] = read_scenes(self.release, split)
        scene = self._scenes[split].get(episode_id)
        if scene is None:
            raise FeatureMissing(f"{self.release / split}: no rows (so no scene) for episode {episode_id}")
        return scene

    def frames(self, split: str, episode_id: str, task_path: str = "") -> np.ndarray:
        scene = self.scene_of(split, episode_id)
        x = np.zeros((1, self.shape[0], 1, 1), dtype=np.float32)
        # A room type or scene not in train has no channel: the model could not have learnt it.
        for i in (self._room_idx.get(room_type(scene)), self._scene_idx.get(scene)):
            if i is not None:
                x[0, i] = 1.0
        return x

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "vocab": self.vocab}


# ---------------------------------------------------------------- factory


def make_features(cfg, train_episodes: list[tuple[str, str]]) -> FeatureSource:
    """The source a new run trains on (``cfg`` is a TrainConfig; episodes are (id, task_path))."""
    base = _make_base(cfg.base_kind, cfg, train_episodes)
    if cfg.features == "blind":
        return BlindFeatures(base.shape, base=base.describe())
    return base


def _make_base(kind: str, cfg, train_episodes) -> FeatureSource:
    if kind == "scene":
        return SceneFeatures.from_train(cfg.release)
    if kind == "symbolic":
        if not cfg.replay:
            raise ValueError("symbolic features need the replay tables: pass --replay DIR")
        return SymbolicFeatures.from_train(cfg.replay, cfg.max_frames, cfg.pool)
    if kind == "symbolic_tokens":
        if not cfg.replay:
            raise ValueError("symbolic_tokens features need the replay tables: pass --replay DIR")
        return SymbolicTokenFeatures(
            cfg.replay, cfg.max_frame_tokens, cfg.frame_instances, cfg.frame_plan_steps
        )
    if not cfg.features_dir:
        raise ValueError("precomputed features need --features-dir DIR")
    src = PrecomputedFeatures(cfg.features_dir, cfg.max_frames, cfg.pool)
    src.infer_shape("train", train_episodes)
    return src


def features_from_description(desc: dict[str, Any], cfg) -> FeatureSource:
    """Rebuild a checkpoint's source; ``cfg`` may point replay / features_dir elsewhere."""
    kind = desc["kind"]
    if kind == "blind":
        return BlindFeatures(desc["shape"], base=desc.get("base"))
    if kind == "scene":
        return SceneFeatures(cfg.release, desc["vocab"])
    if kind == "symbolic":
        if not cfg.replay:
            raise ValueError("symbolic features need the replay tables: pass --replay DIR")
        return SymbolicFeatures(cfg.replay, desc["vocab"], cfg.max_frames, cfg.pool)
    if kind == "symbolic_tokens":
        if not cfg.replay:
            raise ValueError("symbolic_tokens features need the replay tables: pass --replay DIR")
        return SymbolicTokenFeatures(
            cfg.replay, desc["max_words"], desc.get("instances", False), desc.get("plan_steps", False)
        )
    if not cfg.features_dir:
        raise ValueError("precomputed features need --features-dir DIR")
    return PrecomputedFeatures(cfg.features_dir, cfg.max_frames, cfg.pool, shape=desc["shape"])
