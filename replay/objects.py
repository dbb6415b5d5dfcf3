"""What the geometry backend knows about AI2-THOR object types: sizes, pivots, containers, slices,
and AI2-THOR's own objectId format.

The hand sizes below are approximate full extents (x, y, z in metres, in the object's own frame,
x/z the horizontal footprint) of the AI2-THOR 2.1 assets, written from the assets' typical
proportions. ``pivot`` says where the object's transform (the position in ``object_poses`` and in
its objectId) sits in its box: "bottom" (mugs, bottles, furniture standing on the floor), "center"
(fruit, cutlery, boxes) or "top" (a hand towel hangs from its holder).

For movable types the shipped calibration (``replay/data/calibration.json``, made by
``replay calibrate`` from ALFRED's recorded target boxes in train) replaces the hand size and pivot
with fitted ones, and says where the slices of a sliced object lie; ``box_of`` applies it.
"""

from __future__ import annotations

import functools
import math
from decimal import ROUND_HALF_UP, Decimal
from importlib import resources

import numpy as np
import orjson

# Bumped whenever the geometry model (sizes, pivots, rotations, slices, visibility rule) changes:
# replays of different model versions are not comparable. Written to the replay's manifest.json
# ("replay_model_version") and to the stamp beside each states table.
REPLAY_MODEL_VERSION = "4"
CALIBRATION_FILE = "data/calibration.json"

# type → (size x, size y, size z, pivot)
_S = dict[str, tuple[float, float, float, str]]
MOVABLE: _S = {
    "AlarmClock": (0.15, 0.12, 0.08, "bottom"),
    "Apple": (0.09, 0.10, 0.09, "center"),
    "AppleSliced": (0.09, 0.10, 0.03, "center"),
    "BaseballBat": (0.08, 0.85, 0.08, "center"),
    "BasketBall": (0.24, 0.24, 0.24, "center"),
    "Book": (0.22, 0.05, 0.28, "center"),
    "Boots": (0.15, 0.35, 0.30, "bottom"),
    "Bowl": (0.18, 0.08, 0.18, "bottom"),
    "Box": (0.40, 0.30, 0.40, "center"),
    "Bread": (0.14, 0.14, 0.30, "center"),
    "BreadSliced": (0.14, 0.13, 0.03, "center"),
    "ButterKnife": (0.03, 0.02, 0.22, "center"),
    "CD": (0.13, 0.01, 0.13, "center"),
    "Candle": (0.08, 0.15, 0.08, "bottom"),
    "CellPhone": (0.07, 0.01, 0.14, "center"),
    "Cloth": (0.25, 0.02, 0.25, "center"),
    "CreditCard": (0.09, 0.01, 0.05, "center"),
    "Cup": (0.09, 0.14, 0.09, "bottom"),
    "DishSponge": (0.10, 0.04, 0.07, "center"),
    "Egg": (0.05, 0.07, 0.05, "center"),
    "EggCracked": (0.08, 0.03, 0.08, "center"),
    "Fork": (0.03, 0.02, 0.19, "center"),
    "Glassbottle": (0.08, 0.30, 0.08, "bottom"),
    "HandTowel": (0.30, 0.45, 0.05, "top"),
    "Kettle": (0.20, 0.25, 0.20, "bottom"),
    "KeyChain": (0.06, 0.02, 0.08, "center"),
    "Knife": (0.03, 0.02, 0.32, "center"),
    "Ladle": (0.09, 0.05, 0.32, "center"),
    "Laptop": (0.35, 0.03, 0.25, "bottom"),
    "Lettuce": (0.18, 0.18, 0.18, "center"),
    "LettuceSliced": (0.18, 0.18, 0.03, "center"),
    "Mug": (0.10, 0.11, 0.10, "bottom"),
    "Newspaper": (0.30, 0.02, 0.40, "center"),
    "Pan": (0.30, 0.06, 0.50, "center"),
    "PaperTowelRoll": (0.12, 0.28, 0.12, "bottom"),
    "Pen": (0.01, 0.01, 0.15, "center"),
    "Pencil": (0.01, 0.01, 0.18, "center"),
    "PepperShaker": (0.05, 0.12, 0.05, "bottom"),
    "Pillow": (0.45, 0.15, 0.35, "center"),
    "Plate": (0.25, 0.03, 0.25, "center"),
    "Plunger": (0.15, 0.45, 0.15, "bottom"),
    "Pot": (0.28, 0.20, 0.28, "bottom"),
    "Potato": (0.09, 0.07, 0.12, "center"),
    "PotatoSliced": (0.08, 0.06, 0.02, "center"),
    "RemoteControl": (0.05, 0.03, 0.18, "center"),
    "SaltShaker": (0.05, 0.12, 0.05, "bottom"),
    "ScrubBrush": (0.10, 0.30, 0.10, "bottom"),
    "SoapBar": (0.08, 0.03, 0.05, "center"),
    "SoapBottle": (0.08, 0.22, 0.08, "bottom"),
    "Spatula": (0.08, 0.04, 0.33, "center"),
    "Spoon": (0.04, 0.02, 0.18, "center"),
    "SprayBottle": (0.09, 0.26, 0.09, "bottom"),
    "Statue": (0.12, 0.30, 0.12, "bottom"),
    "TeddyBear": (0.30, 0.35, 0.25, "bottom"),
    "TennisRacket": (0.28, 0.68, 0.04, "center"),
    "TissueBox": (0.13, 0.12, 0.24, "bottom"),
    "ToiletPaper": (0.11, 0.11, 0.11, "bottom"),
    "Tomato": (0.08, 0.07, 0.08, "center"),
    "TomatoSliced": (0.08, 0.07, 0.02, "center"),
    "Towel": (0.45, 0.60, 0.06, "top"),
    "Vase": (0.14, 0.30, 0.14, "bottom"),
    "Watch": (0.05, 0.02, 0.05, "center"),
    "WateringCan": (0.30, 0.25, 0.15, "bottom"),
    "WineBottle": (0.08, 0.32, 0.08, "bottom"),
}
# Static objects: their rotation is unknown (only the objectId's position is), so x and z are
# the same (the footprint's smaller side), which keeps a long counter from being "seen" far away.
STATIC: _S = {
    "ArmChair": (0.85, 0.90, 0.85, "bottom"),
    "Bathtub": (0.80, 0.55, 0.80, "bottom"),
    "BathtubBasin": (0.70, 0.40, 0.70, "center"),
    "Bed": (1.40, 0.60, 1.40, "bottom"),
    "Blinds": (1.00, 1.20, 0.05, "center"),
    "Cabinet": (0.50, 0.60, 0.50, "center"),
    "Cart": (0.60, 0.90, 0.60, "bottom"),
    "Chair": (0.50, 0.90, 0.50, "bottom"),
    "CoffeeMachine": (0.25, 0.35, 0.25, "bottom"),
    "CoffeeTable": (0.70, 0.45, 0.70, "bottom"),
    "CounterTop": (0.80, 0.10, 0.80, "top"),
    "Desk": (0.80, 0.75, 0.80, "bottom"),
    "DeskLamp": (0.25, 0.45, 0.25, "bottom"),
    "DiningTable": (1.00, 0.80, 1.00, "bottom"),
    "Drawer": (0.45, 0.18, 0.45, "center"),
    "Dresser": (0.60, 0.90, 0.60, "bottom"),
    "Faucet": (0.10, 0.25, 0.10, "bottom"),
    "FloorLamp": (0.40, 1.70, 0.40, "bottom"),
    "Footstool": (0.40, 0.40, 0.40, "bottom"),
    "Fridge": (0.75, 1.80, 0.75, "bottom"),
    "GarbageCan": (0.35, 0.45, 0.35, "bottom"),
    "HandTowelHolder": (0.25, 0.10, 0.10, "center"),
    "HousePlant": (0.35, 0.50, 0.35, "bottom"),
    "Lamp": (0.30, 0.60, 0.30, "bottom"),
    "LaundryHamper": (0.45, 0.60, 0.45, "bottom"),
    "LaundryHamperLid": (0.45, 0.05, 0.45, "center"),
    "LightSwitch": (0.08, 0.12, 0.02, "center"),
    "Microwave": (0.50, 0.30, 0.50, "bottom"),
    "Mirror": (0.60, 0.80, 0.03, "center"),
    "Ottoman": (0.60, 0.45, 0.60, "bottom"),
    "Safe": (0.40, 0.40, 0.40, "bottom"),
    "Shelf": (0.60, 0.05, 0.60, "center"),
    "ShowerCurtain": (1.00, 1.80, 0.05, "top"),
    "ShowerDoor": (0.90, 1.80, 0.05, "bottom"),
    "ShowerGlass": (0.90, 1.80, 0.05, "bottom"),
    "ShowerHead": (0.15, 0.15, 0.15, "center"),
    "SideTable": (0.50, 0.65, 0.50, "bottom"),
    "Sink": (0.55, 0.25, 0.55, "top"),
    "SinkBasin": (0.45, 0.20, 0.45, "top"),
    "Sofa": (1.00, 0.85, 1.00, "bottom"),
    "StoveBurner": (0.25, 0.05, 0.25, "center"),
    "StoveKnob": (0.05, 0.05, 0.05, "center"),
    "TVStand": (0.90, 0.55, 0.90, "bottom"),
    "Television": (1.00, 0.60, 0.10, "center"),
    "Toaster": (0.28, 0.22, 0.20, "bottom"),
    "Toilet": (0.45, 0.75, 0.45, "bottom"),
    "ToiletPaperHanger": (0.15, 0.10, 0.10, "center"),
    "TowelHolder": (0.60, 0.10, 0.10, "center"),
}
_DEFAULT = (0.20, 0.20, 0.20, "center")

# Receptacles whose closed doors hide what is inside (AI2-THOR: objects in a closed fridge,
# cabinet, drawer, microwave, safe or box are not visible).
HIDING_CONTAINERS = frozenset({"Fridge", "Cabinet", "Drawer", "Microwave", "Safe", "Box"})
OPENABLE = HIDING_CONTAINERS | {
    "Laptop",
    "Book",
    "Toilet",
    "ShowerDoor",
    "ShowerCurtain",
    "Blinds",
    "LaundryHamper",
}

# SliceObject replaces the object by its pieces, named "<parentId>|<Type>Sliced_<i>". The piece counts
# follow the AI2-THOR 2.1 sliced prefabs as far as the ALFRED plans show them (indices up to 6 occur);
# they only decide how many slice ids exist, not which types are seen.
SLICES: dict[str, tuple[str, int]] = {
    "Apple": ("AppleSliced", 8),
    "Bread": ("BreadSliced", 10),
    "Lettuce": ("LettuceSliced", 7),
    "Potato": ("PotatoSliced", 8),
    "Tomato": ("TomatoSliced", 8),
    "Egg": ("EggCracked", 1),
}


INTERIORS_FILE = "data/interiors.json"  # written by ``replay interiors`` (replay.containment)
# The container types whose inferred contents are hidden while they are closed, for the
# negatives: measured precision 1.00 on train, valid_seen and valid_unseen (README, "Fidelity";
# ``replay.containment.trusted_types`` derives the set from the table, the fidelity tests hold it).
TRUSTED_CONTAINERS = frozenset({"Fridge", "Microwave"})


@functools.cache
def interiors() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """type → (low, high) corners of its interior in the container's frame, relative to its
    pivot (read-only arrays); empty when the package ships no fit."""
    f = resources.files("replay").joinpath(INTERIORS_FILE)
    if not f.is_file():
        return {}
    out = {}
    for t, b in orjson.loads(f.read_bytes())["types"].items():
        lo, hi = np.array(b["low"]), np.array(b["high"])
        lo.setflags(write=False)
        hi.setflags(write=False)
        out[t] = (lo, hi)
    return out


@functools.cache
def size_of(obj_type: str) -> tuple[float, float, float, str]:
    """The hand size and pivot of a type (``box_of`` gives the calibrated box)."""
    return MOVABLE.get(obj_type) or STATIC.get(obj_type) or _DEFAULT


def hand_box(obj_type: str) -> tuple[np.ndarray, np.ndarray]:
    """(full size (3,), box centre relative to the pivot (3,)) from the hand table, object frame."""
    sx, sy, sz, pivot = size_of(obj_type)
    lift = {"bottom": sy / 2, "top": -sy / 2}.get(pivot, 0.0)
    return np.array([sx, sy, sz]), np.array([0.0, lift, 0.0])


@functools.cache
def calibration() -> dict:
    """The shipped calibration (empty when the package has none: hand sizes everywhere)."""
    f = resources.files("replay").joinpath(CALIBRATION_FILE)
    return orjson.loads(f.read_bytes()) if f.is_file() else {}


@functools.cache
def box_of(obj_type: str) -> tuple[np.ndarray, np.ndarray]:
    """(full size (3,), box centre relative to the pivot (3,)) in the object's frame: calibrated
    for the types the calibration fitted, else the hand table. Read-only arrays."""
    fit = calibration().get("types", {}).get(obj_type)
    size, centre = (np.array(fit["size"]), np.array(fit["centre"])) if fit else hand_box(obj_type)
    size.setflags(write=False)
    centre.setflags(write=False)
    return size, centre


def slice_offset_of(fit: dict | None, index: int) -> list[float]:
    """Offset of slice ``index`` in its parent's frame in one slice type's calibration entry."""
    offs = (fit or {}).get("offsets") or []
    return offs[index] if index < len(offs) and offs[index] is not None else [0.0, 0.0, 0.0]


def slice_offset(piece_type: str, index: int) -> np.ndarray:
    """Where slice ``index`` of a sliced object lies, in its parent's frame, relative to the
    parent's pivot (zeros where the calibration says nothing)."""
    return np.array(slice_offset_of(calibration().get("slices", {}).get(piece_type), index), dtype=float)


def rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    """Unity's rotation matrix of Euler angles in degrees (z, then x, then y; left-handed, y up):
    columns are the object's local x, y, z axes in world coordinates."""
    cx, sx = math.cos(math.radians(rx)), math.sin(math.radians(rx))
    cy, sy = math.cos(math.radians(ry)), math.sin(math.radians(ry))
    cz, sz = math.cos(math.radians(rz)), math.sin(math.radians(rz))
    ry_m = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rx_m = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    rz_m = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    return ry_m @ rx_m @ rz_m


@functools.cache  # a scene's objects often stand at the same coordinates from episode to episode
def _coord(v: float) -> str:
    # Unity (Mono) formats the float position with "+00.00;-00.00": the float is first taken to
    # 7 significant digits, then rounded half away from zero; a negative that rounds to zero
    # prints as "00.00", a non-negative one as "+00.00" (all verified on ALFRED's plan ids).
    d = Decimal(f"{v:.7g}").quantize(Decimal("0.01"), rounding=ROUND_HALF_UP)
    if d == 0:
        return "00.00" if v < 0 else "+00.00"
    return ("+" if d > 0 else "-") + f"{abs(d):05.2f}"


def thor_object_id(obj_type: str, x: float, y: float, z: float) -> str:
    """AI2-THOR's objectId of an object of ``obj_type`` at (x, y, z): ``Type|+x.xx|+y.yy|+z.zz``."""
    return f"{obj_type}|{_coord(x)}|{_coord(y)}|{_coord(z)}"


def id_position(object_id: str) -> tuple[float, float, float] | None:
    """The position written in an objectId (for a slice or basin, its parent's)."""
    parts = object_id.split("|")
    if len(parts) < 4:
        return None
    try:
        return float(parts[1]), float(parts[2]), float(parts[3])
    except ValueError:
        return None
