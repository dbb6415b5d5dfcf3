"""What the geometry backend knows of a scene as an episode runs: where every object is, what is
open, what the agent holds.

Objects are placed at:

- movable objects: their restored ``object_poses`` position and rotation, with AI2-THOR's
  objectId for it;
- static objects (receptacles, lamps, faucets...): the position written in their objectId, for
  every id that occurs in the plan or in ``FloorPlanN-openable.json``, turned to face the agent
  that works them; a static type with no id there (a window, a painting) has no position and is
  never marked visible.

and follow the episode: a picked-up object (and what it holds) is carried by the agent and
counts as visible while held; a put object lands on its receptacle (where the view's centre ray
meets the receptacle's top, inside a container at its centre); open/close change what a
container hides; slicing replaces an object by its slices, where the calibration puts them.
Which objects start inside a closed container is not recorded by ALFRED: an object whose
position lies within a container's interior (``Fridge, Cabinet, Drawer, Microwave, Safe, Box``)
starts inside it: a trusted one where interiors overlap (a cabinet above a fridge), else the
nearest. A static container's interior is the box fitted on ALFRED's expert pickups in the
container's own frame (``replay.containment``: an object resting on a dresser's top is not in
its drawers; a trusted type's spans every object taken out of one); a type without a fit keeps
its volume. An object the plan
picks up while its inferred container is closed was never inside (the expert picks up only what
it sees). Every container starts closed, as AI2-THOR's scenes do.

Two questions read the containment: ``hidden(o)`` (inside some closed container: it cannot
count as seen) and ``hidden(o, trusted_only=True)`` (inside a closed container of a type whose
inference is trusted, ``replay.objects.TRUSTED_CONTAINERS``: only those may keep an object
from counting as near).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from qagen.sources.episode import NAV_ACTIONS, Episode

from . import camera
from .base import ReplayError, SceneLayout, object_type
from .objects import (
    HIDING_CONTAINERS,
    MOVABLE,
    SLICES,
    TRUSTED_CONTAINERS,
    box_of,
    hand_box,
    id_position,
    interiors,
    rotation,
    slice_offset,
    thor_object_id,
)

# How far outside its box a container still holds an object (object poses sit on shelves, a
# little proud of the pivot-based box we assume).
_CONTAIN_MARGIN = 0.05
_CONTAIN_REACH = np.array([_CONTAIN_MARGIN, 0.02, _CONTAIN_MARGIN])


def _within(d: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(objects, boxes) squared distances of offsets ``d`` (boxes, objects, 3) within ``half`` of
    their box's centre on every axis, inf where outside."""
    inside = np.all(np.abs(d) <= half, axis=2)
    return np.where(inside, np.einsum("bmk,bmk->bm", d, d), np.inf).T


@dataclass
class _Obj:
    oid: str
    type: str
    pivot: np.ndarray  # (3,) transform position
    euler: tuple[float, float, float]  # object_poses rotation (degrees); static objects: zeros
    movable: bool
    container: str | None = None  # hiding container it is inside
    parent: str | None = None  # receptacle it rests on / in (moves with a carried receptacle)
    exists: bool = True
    moved: bool = False  # no longer where the episode placed it (put, or carried)
    children: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.rot, self.axes, self.offset, self.half, self.vol_offset, self.vol_half = _frame(
            self.type, self.euler, self.movable
        )
        self.centre = self.pivot + self.offset

    def move_to(self, pivot: np.ndarray) -> None:
        self.pivot, self.centre, self.moved = pivot, pivot + self.offset, True


@functools.cache
def _frame(obj_type: str, euler: tuple[float, float, float], movable: bool) -> tuple[np.ndarray, ...]:
    """A type's box turned by ``euler``: rotation (3, 3; columns the local axes), half-axis vectors
    (3, 3; rows), box centre relative to the pivot (3,), half extents of its world-aligned hull,
    and the centre and hull of its volume. The volume holds what is inside or on the object; it is
    the box itself, except for a static type, whose calibrated box may be only the face the agent
    sees (a cabinet's front): its volume stays the hand box."""
    rot = rotation(*euler)
    size, offset = box_of(obj_type)
    axes = (rot * (size / 2)).T
    vsize, voffset = (size, offset) if movable else hand_box(obj_type)
    vol = (rot @ voffset, np.abs((rot * (vsize / 2)).T).sum(axis=0))
    out = (rot, axes, rot @ offset, np.abs(axes).sum(axis=0), *vol)
    for a in out:
        a.setflags(write=False)
    return out


class SceneState:
    """Where every known object is, what is open, what the agent holds."""

    def __init__(self, ep: Episode, layout: SceneLayout, poses: np.ndarray, correct: bool = True):
        """``poses``: ``geometry.follow_poses(ep)`` (static objects face the agent that works them).
        ``correct=False`` keeps the inferred containment of the objects the plan picks up (what
        ``replay.containment`` grades)."""
        self.objs: dict[str, _Obj] = {}
        self.open: set[str] = set()
        self.held: str | None = None
        self._made: tuple[list[_Obj], np.ndarray, dict[str, int]] | None = None  # see view()
        self._centres: np.ndarray | None = None  # every object's box centre, in order of creation (a
        # put moves them: _move_tree lets them go)
        for p in ep.object_poses:
            oid = thor_object_id(p.object_type, p.x, p.y, p.z)
            if oid not in self.objs:
                euler = (p.rx, p.ry, p.rz)
                self.objs[oid] = _Obj(oid, p.object_type, np.array([p.x, p.y, p.z]), euler, True)
        static_ids = set(layout.openable)
        # A static object's rotation is not recorded; its front faces the agent that works it: it
        # turns to the agent's heading at the plan's first interaction with it, else at the pose
        # -openable.json stores for it (the calibrated static boxes are measured in that frame).
        facing = {oid: float(v[2]) % 360 for oid, v in layout.openable.items()}
        for la in reversed(ep.low_actions):
            for i in (la.object_id, la.receptacle_object_id):
                if i:
                    static_ids.add(i)
                    facing[i] = float(poses[la.idx, 3])
        for h in ep.high_pddl:
            static_ids.update(
                h.planner[k] for k in ("objectId", "receptacleObjectId") if isinstance(h.planner.get(k), str)
            )
        for oid in sorted(static_ids):
            # a movable object exists only through object_poses: a plan id of a movable type that
            # matches none of them names an object the episode never placed
            if oid in self.objs or self._is_piece(oid) or object_type(oid) in MOVABLE:
                continue
            pos = id_position(oid)
            if pos is None:
                continue
            t = object_type(oid)
            self.objs[oid] = _Obj(oid, t, np.array(pos), (0.0, facing.get(oid, 0.0), 0.0), False)
        self._infer_containment()
        if correct:
            self._release_contradicted(ep)

    @staticmethod
    def _is_piece(oid: str) -> bool:
        parts = oid.split("|")
        return len(parts) > 4 and object_type(oid) != parts[0] and parts[0] in SLICES

    def _infer_containment(self) -> None:
        boxes = [o for o in self.objs.values() if o.type in HIDING_CONTAINERS]
        movable = [o for o in self.objs.values() if o.movable]
        if not boxes or not movable:
            return
        fitted = interiors()
        p = np.stack([o.pivot for o in movable])
        dist = np.full((len(movable), len(boxes)), np.inf)
        framed = [j for j, b in enumerate(boxes) if not b.movable and b.type in fitted]
        if framed:  # in the container's frame, against its interior
            lo, hi = (np.stack(x) for x in zip(*(fitted[boxes[j].type] for j in framed), strict=True))
            turned = np.matmul(p[None] - np.stack([boxes[j].pivot for j in framed])[:, None],
                               np.stack([boxes[j].rot for j in framed]))
            dist[:, framed] = _within(turned - ((lo + hi) / 2)[:, None], ((hi - lo) / 2)[:, None])
        rest = [j for j in range(len(boxes)) if j not in framed]
        if rest:  # its volume, widened a little (poses sit on shelves a little proud of the box)
            centres = np.stack([boxes[j].pivot + boxes[j].vol_offset for j in rest])
            reach = np.stack([boxes[j].vol_half + _CONTAIN_REACH for j in rest])
            dist[:, rest] = _within(p[None] - centres[:, None], reach[:, None])
        ids = np.array([o.oid for o in movable])
        dist[ids[:, None] == np.array([b.oid for b in boxes])[None, :]] = np.inf  # a Box is not in itself
        # Interiors may overlap (a cabinet above a fridge, a microwave built into a cabinet): a
        # trusted type's interior holds exactly what the expert took out of one (precision 1.00,
        # README, "Fidelity"), so it wins over an untrusted one; among the same kind, the nearest.
        trusted = np.array([b.type in TRUSTED_CONTAINERS for b in boxes])
        inside = np.flatnonzero(np.isfinite(dist).any(axis=1))
        near = dist[inside]
        near_trusted = np.where(trusted[None, :], near, np.inf)
        some_trusted = np.isfinite(near_trusted).any(axis=1)
        pick = np.where(some_trusted, near_trusted.argmin(axis=1), near.argmin(axis=1))
        for m, j in zip(inside.tolist(), pick.tolist(), strict=True):
            o, box = movable[m], boxes[j]
            o.container = o.parent = box.oid
            box.children.append(o.oid)

    def first_pickups(self, ep: Episode) -> list[tuple[str, list[str], list[str]]]:
        """(object id, the objects opened and not closed again, those of them opened since the agent
        last moved) at the plan's first pickup of each object (a slice counts as its parent), both
        in opening order. The expert takes an object out of the last container it opened where it
        stands; one it left open behind it (and walked away from) is not where the object was."""
        opened: list[str] = []
        here: list[str] = []
        done: set[str] = set()
        out = []
        for la in ep.low_actions:
            if la.action in NAV_ACTIONS:
                here = []
            elif la.action == "OpenObject":
                opened.append(la.object_id)
                here.append(la.object_id)
            elif la.action == "CloseObject":
                for lst in (opened, here):
                    if la.object_id in lst:
                        lst.remove(la.object_id)
            elif la.action == "PickupObject":
                oid = la.object_id
                base = oid.rsplit("|", 1)[0] if self._is_piece(oid) else oid
                if base not in done:
                    done.add(base)
                    out.append((base, list(opened), list(here)))
        return out

    def _release_contradicted(self, ep: Episode) -> None:
        """Take out of its container every object the plan picks up (first time) while the inferred
        container is closed: ALFRED's planner only picks up what it sees, so it never was inside."""
        for base, opened, _ in self.first_pickups(ep):
            o = self.objs.get(base)
            chain, c = [], o.container if o is not None else None
            while c is not None and c not in chain:
                chain.append(c)
                c = self.objs[c].container
            if chain and not all(c in opened for c in chain):
                self._detach(o)

    # -- queries -------------------------------------------------------------------------
    def hidden(self, o: _Obj, trusted_only: bool = False) -> bool:
        """Inside a closed container (with ``trusted_only``: a closed one of a trusted type)."""
        if o.container is None:  # most objects: no walk, no set
            return False
        seen: set[str] = set()
        while o.container is not None and o.container not in seen:
            c = self.objs[o.container]
            if o.container not in self.open and (not trusted_only or c.type in TRUSTED_CONTAINERS):
                return True
            seen.add(o.container)
            o = c
        return False

    def carried(self) -> list[str]:
        """The held object and everything resting in it."""
        if self.held is None:
            return []
        out, todo = [], [self.held]
        while todo:
            oid = todo.pop()
            out.append(oid)
            todo.extend(self.objs[oid].children)
        return out

    def view(self) -> tuple[list[_Obj], np.ndarray, np.ndarray, np.ndarray]:
        """Now, as arrays over every object in order of creation (objects are added, never removed):
        the objects; those that can be near (not gone, not carried, not inside a closed trusted
        container) as their numbers in id order; which of those are hidden (inside any closed
        container: never seen); every object's box centre."""
        if self._made is None or len(self._made[0]) != len(self.objs):  # slicing adds objects
            made = list(self.objs.values())
            by_id = np.array(sorted(range(len(made)), key=lambda i: made[i].oid), np.int64)
            self._made = made, by_id, {o.oid: i for i, o in enumerate(made)}
            self._centres = None
        made, by_id, number = self._made
        if self._centres is None:
            self._centres = np.array([o.centre for o in made]).reshape(-1, 3)
        out = np.zeros(len(made), bool)  # not near: gone, carried, or inside a closed trusted container
        hidden = np.zeros(len(made), bool)
        for i, o in enumerate(made):
            if o.container is None and o.exists:  # most objects
                continue
            if not o.exists:
                out[i] = True
            elif self.hidden(o):
                hidden[i] = True
                out[i] = self.hidden(o, trusted_only=True)
        out[[number[i] for i in self.carried()]] = True
        live = by_id[~out[by_id]]
        return made, live, hidden[live], self._centres

    def get(self, oid: str, k: int) -> _Obj:
        o = self.objs.get(oid)
        if o is None and self._is_piece(oid):
            parent = self.objs.get(oid.rsplit("|", 1)[0])
            if parent is not None and not parent.exists:  # a slice beyond the pieces made
                o = self._add_piece(parent, oid)
        if o is None or not o.exists:
            raise ReplayError(f"low action {k}: object {oid} is not in the scene")
        return o

    # -- effects -------------------------------------------------------------------------
    def _detach(self, o: _Obj) -> None:
        if o.parent is not None and o.parent in self.objs:
            kids = self.objs[o.parent].children
            if o.oid in kids:
                kids.remove(o.oid)
        o.parent = o.container = None

    def _move_tree(self, o: _Obj, delta: np.ndarray) -> None:
        self._centres = None
        o.move_to(o.pivot + delta)
        for c in o.children:
            self._move_tree(self.objs[c], delta)

    def _add_piece(self, parent: _Obj, oid: str) -> _Obj:
        """Slice ``<parent>|<Type>Sliced_<i>``: where the calibration puts slice i, in the parent's frame."""
        t = object_type(oid)
        i = int(oid.rsplit("_", 1)[1]) if oid.rsplit("_", 1)[1].isdigit() else 0
        pivot = parent.pivot + parent.rot @ slice_offset(t, i)
        piece = _Obj(oid, t, pivot, parent.euler, True, parent.container, parent.parent, moved=parent.moved)
        if parent.parent is not None:
            self.objs[parent.parent].children.append(oid)
        self.objs[oid] = piece
        return piece

    def apply(self, k: int, action: str, oid: str | None, rid: str | None, pose: np.ndarray) -> None:
        if action == "PickupObject":
            o = self.get(oid, k)
            if self.held is not None:
                raise ReplayError(f"low action {k}: PickupObject {oid} while holding {self.held}")
            if self.hidden(o):
                raise ReplayError(f"low action {k}: PickupObject {oid} inside closed {o.container}")
            self._detach(o)
            self.held = oid
        elif action == "PutObject":
            if self.held is None:
                raise ReplayError(f"low action {k}: PutObject with empty hands")
            o = self.objs[self.held]
            if oid is not None and oid != self.held:
                raise ReplayError(f"low action {k}: PutObject {oid} while holding {self.held}")
            if rid is None:
                raise ReplayError(f"low action {k}: PutObject without receptacleObjectId")
            r = self.get(rid, k)
            self._move_tree(o, self._landing(o, r, pose) - o.pivot)
            o.parent = r.oid
            o.container = r.oid if r.type in HIDING_CONTAINERS else None
            r.children.append(o.oid)
            self.held = None
        elif action in ("OpenObject", "CloseObject"):
            r = self.get(oid, k)
            (self.open.add if action == "OpenObject" else self.open.discard)(r.oid)
        elif action == "SliceObject":
            o = self.get(oid, k)
            if o.type in SLICES:
                o.exists = False
                piece_type, n = SLICES[o.type]
                for i in range(n):
                    self._add_piece(o, f"{oid}|{piece_type}_{i}")
        elif action in ("ToggleObjectOn", "ToggleObjectOff"):
            self.get(oid, k)

    def _landing(self, o: _Obj, r: _Obj, pose: np.ndarray) -> np.ndarray:
        """Pivot position of ``o`` put on / in ``r``."""
        rc, rh = r.pivot + r.vol_offset, r.vol_half
        if r.type in HIDING_CONTAINERS:
            spot = rc.copy()
        else:
            # where the view's centre ray meets the receptacle's top, kept inside its footprint
            top = rc[1] + rh[1]
            eye, axes = camera.frames(pose[None, :])
            e, f = eye[0], axes[0, 2]
            t = (top - e[1]) / f[1] if f[1] < -1e-6 else None
            hit = e + t * f if t is not None and t > 0 else rc
            spot = np.array(
                [
                    np.clip(hit[0], rc[0] - rh[0], rc[0] + rh[0]),
                    top,
                    np.clip(hit[2], rc[2] - rh[2], rc[2] + rh[2]),
                ]
            )
        # the box's centre at the spot (in a container) or its bottom on it (on a receptacle)
        lift = np.array([0.0, 0.0 if r.type in HIDING_CONTAINERS else o.half[1], 0.0])
        return spot + lift - o.offset
