"""The agent's camera as ALFRED configured AI2-THOR: poses → camera frames, boxes → visibility.

Everything is vectorised over states (rows) and objects (columns) with numpy, so one episode's
visibility is a handful of array operations.

Conventions (checked against ALFRED's recorded pickup boxes, see ``replay report``):
- the camera sits ``CAMERA_HEIGHT`` = 0.675 m above the agent's position (``init_action.y`` ≈ 0.90
  is the agent's, so the eye is at ≈ 1.58 m);
- rotation 0 looks along +z, 90 along +x; a positive horizon pitches the view down;
- a square 300×300 image with a 60° field of view, so the focal length is 150 / tan 30° px.
"""

from __future__ import annotations

import math

import numpy as np

CAMERA_HEIGHT = 0.675
FOV_DEG = 60.0
IMAGE_SIZE = 300
FOCAL = (IMAGE_SIZE / 2) / math.tan(math.radians(FOV_DEG / 2))
VISIBILITY_DISTANCE = 1.5

_F = np.array([-1.0, -1 / 3, 1 / 3, 1.0])
_GRID = np.stack(np.meshgrid(_F, _F, _F, indexing="ij"), axis=-1).reshape(-1, 3)  # unit-box samples
_GRID_CORNERS = np.flatnonzero(np.all(np.abs(_GRID) == 1.0, axis=1))  # the box's corners among them
_CORNERS = np.stack(np.meshgrid([-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0], indexing="ij"), axis=-1).reshape(-1, 3)


def frames(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """poses (S, 5) of x, y, z, rotation, horizon → eye positions (S, 3) and axes (S, 3, 3):
    rows right, up, forward in world coordinates."""
    poses = np.asarray(poses, dtype=np.float64)
    th = np.radians(poses[:, 3])
    ph = np.radians(poses[:, 4])
    st, ct, sp, cp = np.sin(th), np.cos(th), np.sin(ph), np.cos(ph)
    zero = np.zeros_like(th)
    right = np.stack([ct, zero, -st], axis=1)
    up = np.stack([st * sp, cp, ct * sp], axis=1)
    fwd = np.stack([st * cp, -sp, ct * cp], axis=1)
    eye = poses[:, :3] + np.array([0.0, CAMERA_HEIGHT, 0.0])
    return eye, np.stack([right, up, fwd], axis=1)


def project(
    points: np.ndarray,
    poses: np.ndarray | None = None,
    cam_frames: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Pixel coordinates (S, N, 2) of world points (N, 3) seen from poses (S, 5) (or their
    ``frames``); NaN behind the camera."""
    eye, axes = cam_frames if cam_frames is not None else frames(poses)
    d = np.asarray(points, dtype=np.float64)[None, :, :] - eye[:, None, :]
    cam = np.einsum("snk,sak->sna", d, axes)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = IMAGE_SIZE / 2 + FOCAL * cam[..., 0] / cam[..., 2]
        v = IMAGE_SIZE / 2 - FOCAL * cam[..., 1] / cam[..., 2]
    behind = cam[..., 2] <= 1e-6
    u[behind] = np.nan
    v[behind] = np.nan
    return np.stack([u, v], axis=-1)


def side_planes(half_fov_deg: float) -> np.ndarray:
    """(4, 3) inward normals of the frustum's side planes, camera coordinates (right, up, forward)."""
    c, s = math.cos(math.radians(half_fov_deg)), math.sin(math.radians(half_fov_deg))
    return np.array([[-c, 0.0, s], [c, 0.0, s], [0.0, -c, s], [0.0, c, s]])


def pairs_visible(
    d: np.ndarray,
    box_axes: np.ndarray,
    cam_axes: np.ndarray,
    max_distance: float = VISIBILITY_DISTANCE,
    half_fov_deg: float = FOV_DEG / 2,
    pair_state: np.ndarray | None = None,
    pair_box: np.ndarray | None = None,
) -> np.ndarray:
    """(P,) bool for P (state, box) pairs: box p is in view from its state's camera.

    ``d`` (P, 3) is box centre minus eye; ``box_axes`` the boxes' half-axis vectors (rows, world
    coordinates) and ``cam_axes`` the cameras' right/up/forward rows (``frames``), either one
    (P, 3, 3) a pair or indexed by ``pair_box`` / ``pair_state`` (P,).

    In view means some of the box is inside the frustum (``half_fov_deg`` either side of the view
    axis, horizontally and vertically) and the box lies within ``max_distance`` of the eye the way
    AI2-THOR 2.1 measures it: its candidates are the colliders touching a capsule of that radius
    that runs from the eye straight down, so a box below eye level counts by its horizontal distance
    from the eye and one above it by the distance to the eye. There is no occlusion model.
    """
    rule = [(max_distance, half_fov_deg)]
    return pairs_in_view(d, box_axes, cam_axes, rule, pair_state, pair_box)[0]


def pairs_in_view(
    d: np.ndarray,
    box_axes: np.ndarray,
    cam_axes: np.ndarray,
    rules: list[tuple[float, float]],
    pair_state: np.ndarray | None = None,
    pair_box: np.ndarray | None = None,
) -> list[np.ndarray]:
    """``pairs_visible`` under several rules (max_distance, half_fov_deg) at once, one (P,) bool
    array a rule: the pairs' camera coordinates are computed once for all of them."""
    P = len(d)
    outs = [np.zeros(P, dtype=bool) for _ in rules]
    if P == 0:
        return outs
    hull = np.abs(box_axes).sum(axis=1)  # half extents of the world-aligned hulls
    hw = hull if pair_box is None else hull[pair_box]
    gap = np.maximum(np.abs(d) - hw, 0.0)
    # the capsule reaches down from the eye: only a box wholly above the eye has a vertical gap
    gap[:, 1] = np.maximum(d[:, 1] - hw[:, 1], 0.0)
    dist2 = _sum3(gap * gap)
    idx = np.flatnonzero(dist2 <= max(r for r, _ in rules) ** 2)
    if not len(idx):
        return outs
    dist2 = dist2[idx]
    cams = idx if pair_state is None else pair_state[idx]
    boxes = idx if pair_box is None else pair_box[idx]
    cc = _rows_dot(d[idx], cam_axes[cams])  # box centres in camera coordinates
    # A box's half-axes in camera coordinates depend only on the box and the camera's turn, and
    # most pairs share both with others: they are computed once per distinct (camera, box).
    combo, pair_combo = np.unique(cams * len(box_axes) + boxes, return_inverse=True)
    ac = np.matmul(box_axes[combo % len(box_axes)], cam_axes[combo // len(box_axes)].transpose(0, 2, 1))
    # plane by plane (4 a rule): the box's most inward corner on the inner side of each side plane
    planes = np.concatenate([side_planes(fov) for _, fov in rules]).T  # (3, 4 R)
    spread = np.abs(ac @ planes).sum(axis=1)
    reach = (cc @ planes + spread[pair_combo]).reshape(len(idx), len(rules), 4)
    # (pairs, rules): inside all 4 planes (the least reach of four, without a reduction per pair)
    least = np.minimum(np.minimum(reach[..., 0], reach[..., 1]), reach[..., 2])
    inside = np.minimum(least, reach[..., 3]) >= 0.0
    for r, (out, (max_distance, half_fov_deg)) in enumerate(zip(outs, rules, strict=True)):
        cand = inside[:, r] & (dist2 <= max_distance * max_distance)
        # The plane tests alone let a big box beside the frustum through (it reaches into each
        # half space, just not into their intersection). A box whose centre is in view is in view;
        # for the others that pass, sample a 4x4x4 grid over the box (its faces included) and need
        # a sample in view, as AI2-THOR needs one of an object's visibility points in the viewport.
        tan = math.tan(math.radians(half_fov_deg))
        centred = _in_view(cc, tan)
        hit = cand & centred
        rest = np.flatnonzero(cand & ~centred)
        if len(rest):
            # nearly every such box has a corner in view: the other samples are tried only for
            # the few that have none (the same outcome, for an eighth of the work)
            box = ac[pair_combo[rest]]
            corners = cc[rest][:, None, :] + np.matmul(_GRID[_GRID_CORNERS][None], box)  # (n, 8, 3)
            seen = _in_view(corners, tan).any(axis=1)
            left = np.flatnonzero(~seen)
            if len(left):
                pts = cc[rest[left]][:, None, :] + np.matmul(_GRID[None], box[left])  # (n, 64, 3)
                seen[left] = _in_view(pts, tan).any(axis=1)
            hit[rest] = seen
        out[idx] = hit
    return outs


def as_axes(half: np.ndarray) -> np.ndarray:
    """Half extents (N, 3) of world-aligned boxes → their half-axis vectors (N, 3, 3)."""
    half = np.asarray(half, dtype=np.float64)
    return half[:, :, None] * np.eye(3)[None]


def boxes_visible(
    centres: np.ndarray,
    box_axes: np.ndarray,
    poses: np.ndarray,
    max_distance: float = VISIBILITY_DISTANCE,
    half_fov_deg: float = FOV_DEG / 2,
    cam_frames: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(S, N) bool: box n (centre, half-axis vectors (N, 3, 3), or half extents (N, 3) of a
    world-aligned box) is in view from pose s; see ``pairs_visible``."""
    centres = np.asarray(centres, dtype=np.float64)
    box_axes = np.asarray(box_axes, dtype=np.float64)
    if box_axes.ndim == 2:
        box_axes = as_axes(box_axes)
    S, N = len(poses), len(centres)
    if S == 0 or N == 0:
        return np.zeros((S, N), dtype=bool)
    eye, axes = cam_frames if cam_frames is not None else frames(poses)
    d = (centres[None, :, :] - eye[:, None, :]).reshape(-1, 3)
    a = np.broadcast_to(box_axes[None], (S, N, 3, 3)).reshape(-1, 3, 3)
    c = np.broadcast_to(axes[:, None], (S, N, 3, 3)).reshape(-1, 3, 3)
    return pairs_visible(d, a, c, max_distance, half_fov_deg).reshape(S, N)


def box_pixels(
    centre: np.ndarray,
    box_axes: np.ndarray,
    pose: np.ndarray | None = None,
    cam_frames: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[float, ...] | None:
    """The frame-clipped pixel box [u1, v1, u2, v2] a box (centre (3,), half-axes (3, 3)) covers
    from one pose (or its ``frames``); None when a corner is behind the camera or the box misses
    the frame."""
    eye, cam = cam_frames if cam_frames is not None else frames(np.asarray(pose, dtype=np.float64)[None])
    b = project_boxes(centre[None], box_axes[None], eye[:1], cam[:1])[0]
    if not np.all(np.isfinite(b)) or b[2] <= b[0] or b[3] <= b[1]:
        return None
    return tuple(round(float(v), 2) for v in b)


def project_at(points: np.ndarray, eye: np.ndarray, cam: np.ndarray) -> np.ndarray:
    """(n, 2) pixels of n world points, point i seen from camera i (eye (n, 3), axes (n, 3, 3));
    NaN behind the camera."""
    d = points - eye
    c = (d[:, None, :] * cam).sum(axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = IMAGE_SIZE / 2 + FOCAL * np.stack([c[:, 0], -c[:, 1]], 1) / c[:, 2:3]
    uv[c[:, 2] <= 1e-6] = np.nan
    return uv


def project_boxes(centre: np.ndarray, box_axes: np.ndarray, eye: np.ndarray, cam: np.ndarray) -> np.ndarray:
    """(n, 4) frame-clipped pixel boxes [u1, v1, u2, v2] of n boxes (centres (n, 3), half-axes
    (n, 3, 3)), box i seen from camera i; NaN where a corner is behind the camera (an empty box,
    u2 <= u1 or v2 <= v1, where it misses the frame)."""
    corners = centre[:, None, :] + np.matmul(_CORNERS[None], box_axes)  # (n, 8, 3)
    cc = np.matmul(corners - eye[:, None, :], cam.transpose(0, 2, 1))
    z = cc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = IMAGE_SIZE / 2 + FOCAL * cc[..., 0] / z
        v = IMAGE_SIZE / 2 - FOCAL * cc[..., 1] / z
    out = np.clip(np.stack([u.min(1), v.min(1), u.max(1), v.max(1)], axis=1), 0, IMAGE_SIZE)
    out[np.any(z <= 1e-6, axis=1)] = np.nan
    return out


def _sum3(a: np.ndarray) -> np.ndarray:
    """``a.sum(axis=-1)`` of a last axis of three, the same floats (numpy sums three items left to
    right), without a reduction call per row."""
    return a[..., 0] + a[..., 1] + a[..., 2]


def _rows_dot(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``out[i, a] = m[i, a] · v[i]`` for m (n, 3, 3) and v (n, 3): each sum of three products
    taken left to right, as ``(v[:, None, :] * m).sum(axis=2)`` takes it (the same floats),
    without a reduction call per element."""
    x, y, z = v[:, 0:1], v[:, 1:2], v[:, 2:3]
    return x * m[:, :, 0] + y * m[:, :, 1] + z * m[:, :, 2]


def _in_view(cam: np.ndarray, tan: float) -> np.ndarray:
    """Camera-coordinate points (..., 3) inside the square frustum of half-angle atan(tan)."""
    z = cam[..., 2]
    return (z > 1e-6) & (np.abs(cam[..., 0]) <= tan * z) & (np.abs(cam[..., 1]) <= tan * z)
