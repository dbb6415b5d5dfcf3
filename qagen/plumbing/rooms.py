"""Where an episode happened: the room type of an AI2-THOR scene (an episode source may name it
instead, ``qagen.sources.episode.Episode.room``).

AI2-THOR numbers its scenes by room: FloorPlan1-30 kitchens, 201-230 living rooms, 301-330
bedrooms, 401-430 bathrooms, so the room type is ``scene_num // 100``. Any frame shows it,
which is why the audit (``qagen.release.audit_context``) and the trainer's ``scene`` arm measure how
much of the corpus it answers.
"""

from __future__ import annotations

import re
from functools import lru_cache

ROOM_NAMES = {0: "kitchen", 2: "living room", 3: "bedroom", 4: "bathroom"}
_SCENE = re.compile(r"FloorPlan(\d+)(?:_physics)?")


@lru_cache(maxsize=1024)  # a split's rows ask it of a few hundred scenes
def scene_num(scene: str) -> int:
    """``"FloorPlan202"`` → 202; a ValueError naming the value for anything else."""
    m = _SCENE.fullmatch(scene or "")
    if m is None:
        raise ValueError(f"scene {scene!r} is not of the form FloorPlanN")
    return int(m.group(1))


def room_type(scene: str) -> int:
    """``"FloorPlan202"`` → 2 (living room); see ``ROOM_NAMES``."""
    return scene_num(scene) // 100
