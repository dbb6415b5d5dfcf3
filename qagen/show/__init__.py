"""The episode viewer (the module ``qagen.show`` before the stage folders; its names still
resolve here): ``viewer`` gathers an episode's inputs and writes its page, ``page``
lays out the HTML, ``draw`` draws the top-down map and the frame overlays."""

import importlib
from typing import Any


def __getattr__(name: str) -> Any:
    # ``qagen.show.show_episode`` and the viewer's other names, as when the viewer was the module
    # ``qagen.show``; loaded on first use (the viewer loads the replay's geometry).
    if name.startswith("__"):
        raise AttributeError(name)
    viewer = importlib.import_module("qagen.show.viewer")
    try:
        return getattr(viewer, name)
    except AttributeError:
        raise AttributeError(f"module 'qagen.show' has no attribute {name!r}") from None
