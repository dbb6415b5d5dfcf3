"""Which of ALFRED's frames shows each replay state.

ALFRED's ``traj_data.json`` lists its frames in ``images``: ``{"low_idx", "high_idx",
"image_name"}``, several per low action (smooth navigation renders the frames between two poses,
and ten frames of the last pose close the trajectory, all under the last ``low_idx``). The frame a
low action is taken from is the first one under its ``low_idx`` (it is saved before the action
runs); the final state is the last frame. This is how ALFRED's own models pick one frame per
action (``models/model/seq2seq_im_mask.py``: ``keep[low_idx]`` is the first, ``keep[-1]`` the last),
and it matches the replay tables' indexing: state k is the state low action k is executed from,
state L the final one. Names are ALFRED's own (``000000042.png``; the full dataset ships them as
``raw_images/000000042.jpg``).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import msgspec

from .alfred import AlfredSource
from .base import Unreadable
from .episode import Episode, EpisodeError, parse_episode_and_images


class _Image(msgspec.Struct):
    low_idx: int
    image_name: str


class _Plan(msgspec.Struct):
    low_actions: list[msgspec.Raw]


class _Frames(msgspec.Struct):
    task_id: str
    plan: _Plan
    images: list[_Image] = []


_DECODER = msgspec.json.Decoder(_Frames)


def state_frames(images: list[tuple[int, str]], n_low: int) -> tuple[str | None, ...]:
    """The frame of each of the ``n_low + 1`` states: for state k < n_low the first image of
    ``low_idx`` k (None when ALFRED lists none), for the final state the last image."""
    first: dict[int, str] = {}
    for low, name in images:
        first.setdefault(low, name)
    last = images[-1][1] if images else None
    return tuple(first.get(k) for k in range(n_low)) + (last,)


def trajectory_frames(data: bytes) -> tuple[str, tuple[str | None, ...]] | None:
    """A traj_data.json's task_id and the frame of each of its states (the ``images`` list and the
    count of low actions are all that is decoded); None for a file that does not decode (ingest
    quarantines it, so it has no episode rows)."""
    try:
        d = _DECODER.decode(data)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    return d.task_id, state_frames([(i.low_idx, i.image_name) for i in d.images], len(d.plan.low_actions))


def split_frames(src: AlfredSource, split: str) -> dict[str, tuple[str | None, ...]]:
    """episode_id (ALFRED task_id) → the frame of each of its states, for a whole split."""
    return dict(f for raw in src.iter_split(split) if (f := trajectory_frames(raw.data)) is not None)


Frames = tuple[str | None, ...]


def episodes_with_frames(src: Any, split: str, part: int = 0,
                         parts: int = 1) -> Iterator[tuple[Episode | Unreadable, Frames | None]]:
    """``src.episodes(split, part, parts)``, each with the frame of each of its states where the
    source has them (None where not): ALFRED's from the same file as the episode, so that ingest
    reads the archives once; another source's from its ``state_frames(split)``."""
    if isinstance(src, AlfredSource):
        for raw in src.iter_split(split, part, parts):
            try:  # one decode of the file for both (a second one took a fifth of ingest)
                ep, images = parse_episode_and_images(raw.data, raw.split, raw.task_path, raw.source)
            except EpisodeError:
                yield src.parse(raw), None  # its reason, as the source gives it
                continue
            yield ep, None if images is None else state_frames(images, len(ep.low_actions))
        return
    own = getattr(src, "state_frames", None)
    frames = (own(split) if own is not None else None) or {}
    for ep in src.episodes(split, part, parts):
        yield ep, None if isinstance(ep, Unreadable) else frames.get(ep.episode_id)


def source_frames(src: Any, split: str) -> dict[str, tuple[str | None, ...]] | None:
    """The frames of a split's states where the episode source has them: ALFRED's ``images``, or
    a source's own ``state_frames(split)`` (a plain file whose lines carry ``frames``); else None."""
    if isinstance(src, AlfredSource):
        return split_frames(src, split)
    own = getattr(src, "state_frames", None)
    return own(split) if own is not None else None


__all__ = ["episodes_with_frames", "source_frames", "split_frames", "state_frames", "trajectory_frames"]
