"""A walker drawn with capsules, not with the fitter's body: motion-capture skeletons in clothes, seen side-on.

The fitter models a person with superquadrics of anthropometric proportions (``gait_fitter.body``). Scoring it
only on walks drawn by that model tells nothing about people of another build. This module draws a
:class:`gait_sim.mocap.MocapWalk` (its own skeleton: DeepMimic's humanoid, with the capture's real root
motion, trunk lean and foot roll) as a figure of its own:

- tapered capsules for the thighs, shanks, feet, upper arms and forearms, with girths of a
  :class:`CapsuleBody` (trousers make the thighs wide), a torso capsule from below the hips to the neck with
  the front-to-back depth of a jacket, a neck and a head disc;
- segment lengths scaled per segment (thigh, shank, trunk, upper arm, forearm) along the skeleton's own
  segment directions, so every sagittal angle is exactly the capture's; the body is then re-planted so the
  foot on the floor stays where the capture put it, and scaled to a standing height;
- clothes-like flat colours with stripes, far-side limbs at 60 % brightness, a static textured background
  (a wall of random panels, a tiled floor in perspective) and Gaussian noise.

Nothing here imports the fitter's body, kinematics or renderer. The ground truth of a render is the sagittal
angles of the drawn skeleton (:func:`sagittal_angles`, the JointState convention of ``docs/design.md``), the
key frames (the frame of maximal ankle separation in each double-support interval) and footprints (mid-stance
sole point of each stance), as :mod:`gait_sim.render_folder` writes them.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import cv2
import numpy as np

from gait_common.camera import CameraModel

#: Skeleton points a capsule walk carries (ground frame, m).
POINT_NAMES = ('root', 'chest', 'neck', 'head') + tuple(
    f'{s}_{n}' for s in ('l', 'r') for n in ('hip', 'knee', 'ankle', 'heel', 'toe', 'shoulder', 'elbow', 'wrist'))
#: Limb columns of :func:`sagittal_angles` (JointState order of the limb joints).
ANGLE_COLUMNS = ('l_p_hip', 'r_p_hip', 'l_knee', 'r_knee', 'l_p_shoulder', 'r_p_shoulder', 'l_elbow', 'r_elbow')
#: A foot is on the floor when its lowest sole point is within this of the floor (m).
CONTACT_M = 0.02


@dataclass(frozen=True)
class CapsuleBody:
    """Build, girths and colours of a capsule figure (lengths and radii in metres at ``height_m``).

    Radii pairs are (proximal, distal). Depths are front-to-back extents of the torso (what a side view
    shows), clothes included.
    """

    height_m: float = 1.70
    thigh_scale: float = 1.0
    shank_scale: float = 1.0
    trunk_scale: float = 1.0
    upper_arm_scale: float = 1.0
    forearm_scale: float = 1.0
    thigh_radius_m: tuple[float, float] = (0.085, 0.060)
    shank_radius_m: tuple[float, float] = (0.055, 0.040)
    foot_radius_m: float = 0.035
    upper_arm_radius_m: tuple[float, float] = (0.048, 0.040)
    forearm_radius_m: tuple[float, float] = (0.040, 0.030)
    pelvis_depth_m: float = 0.26
    chest_depth_m: float = 0.28
    #: The torso (jacket) reaches this far below the hip joints, along the trunk.
    torso_below_hips_m: float = 0.08
    neck_radius_m: float = 0.05
    head_radius_m: float = 0.105
    #: BGR colours.
    shirt: tuple[int, int, int] = (150, 90, 40)
    trousers: tuple[int, int, int] = (60, 60, 70)
    skin: tuple[int, int, int] = (120, 150, 200)
    shoes: tuple[int, int, int] = (30, 30, 35)
    hair: tuple[int, int, int] = (30, 40, 60)
    #: Sleeves of the shirt's colour down to the elbow (else bare arms).
    sleeves: bool = True

    def __post_init__(self) -> None:
        for name in ('height_m', 'thigh_scale', 'shank_scale', 'trunk_scale', 'upper_arm_scale', 'forearm_scale',
                     'foot_radius_m', 'pelvis_depth_m', 'chest_depth_m', 'neck_radius_m', 'head_radius_m'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                msg = f'CapsuleBody.{name} must be a finite number > 0, got {v!r}'
                raise ValueError(msg)
        for name in ('thigh_radius_m', 'shank_radius_m', 'upper_arm_radius_m', 'forearm_radius_m'):
            v = getattr(self, name)
            if len(v) != 2 or not all(math.isfinite(r) and r > 0 for r in v):
                msg = f'CapsuleBody.{name} must be two finite radii > 0, got {v!r}'
                raise ValueError(msg)


@dataclass(frozen=True, eq=False)
class CapsuleWalk:
    """A skeleton walk ready to draw: points per frame in ``gait_ground`` and its sagittal truth.

    Attributes
    ----------
    points : dict of str to (N, 3) array
        :data:`POINT_NAMES` (m).
    heading : (N,) array
        Walking direction (rad; 0 = +x, pi = -x), the plane the sagittal angles are measured in.
    angles : (N, 8) array
        :data:`ANGLE_COLUMNS` (rad).
    fps : float
    body : CapsuleBody
    source : str
    """

    points: dict = field(repr=False)
    heading: np.ndarray = field(repr=False)
    angles: np.ndarray = field(repr=False)
    fps: float
    body: CapsuleBody
    source: str = ''

    @property
    def n_frames(self) -> int:
        return int(self.heading.shape[0])


def sagittal_angles(points: dict, heading: np.ndarray) -> np.ndarray:
    """Sagittal limb angles ``(N, 8)`` (rad, :data:`ANGLE_COLUMNS`) of skeleton points.

    A segment ``v`` (proximal -> distal) has the angle ``atan2(v . h, -v_z)`` from the downward vertical in the
    vertical plane of the heading ``h``, + with the distal end ahead; knee = thigh - shank, elbow =
    forearm - upper arm (flexion +).
    """
    yaw = np.asarray(heading, float)
    h = np.stack([np.cos(yaw), np.sin(yaw)], axis=1)

    def seg(a: str, b: str) -> np.ndarray:
        v = points[b] - points[a]
        return np.arctan2(np.einsum('ij,ij->i', v[:, :2], h), -v[:, 2])

    def wrap(a: np.ndarray) -> np.ndarray:
        return (a + math.pi) % (2 * math.pi) - math.pi

    out = np.empty((yaw.shape[0], 8))
    for k, s in enumerate(('l', 'r')):
        thigh, shank = seg(f'{s}_hip', f'{s}_knee'), seg(f'{s}_knee', f'{s}_ankle')
        upper, fore = seg(f'{s}_shoulder', f'{s}_elbow'), seg(f'{s}_elbow', f'{s}_wrist')
        out[:, 0 + k], out[:, 2 + k] = thigh, wrap(thigh - shank)
        out[:, 4 + k], out[:, 6 + k] = upper, wrap(fore - upper)
    return out


def _soles(points: dict) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2, 3) sole midpoints (heel and toe mean) and (N, 2) lowest sole heights, left and right."""
    mid = np.stack([(points[f'{s}_heel'] + points[f'{s}_toe']) / 2 for s in ('l', 'r')], axis=1)
    low = np.stack([np.minimum(points[f'{s}_heel'][:, 2], points[f'{s}_toe'][:, 2]) for s in ('l', 'r')], axis=1)
    return mid, low


def _rotate_z(points: dict, angle: float) -> dict:
    c, s = math.cos(angle), math.sin(angle)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return {k: v @ R.T for k, v in points.items()}


def capsule_walk(walk, body: CapsuleBody | None = None, *, direction: int = 1, depth_y_m: float = 5.0,
                 start_x_m: float | None = None) -> CapsuleWalk:
    """The skeleton of a mocap walk, rebuilt with ``body``'s proportions and placed for a side view.

    Parameters
    ----------
    walk : gait_sim.mocap.MocapWalk
        Its ``points`` (ground frame) and ``poses[:, 3]`` (heading) are used.
    body : CapsuleBody, optional
    direction : {1, -1}
        Walk toward +x (heading 0) or -x (pi).
    depth_y_m : float
        Mean ground y of the root (distance from the camera plane, m).
    start_x_m : float, optional
        Root x at the first frame; default: the walk centred on x = 0.
    """
    if direction not in (1, -1):
        msg = f'direction must be +1 or -1, got {direction}'
        raise ValueError(msg)
    body = body or CapsuleBody()
    missing = [n for n in POINT_NAMES if n not in walk.points]
    if missing:
        msg = f'the walk has no points {missing}'
        raise ValueError(msg)
    yaw = np.asarray(walk.poses[:, 3], float)
    mean_yaw = math.atan2(float(np.mean(np.sin(yaw))), float(np.mean(np.cos(yaw))))
    turn = (0.0 if direction == 1 else math.pi) - mean_yaw
    ref = _rotate_z({k: np.asarray(v, float) for k, v in walk.points.items() if k in POINT_NAMES}, turn)
    heading = yaw + turn
    # Segment lengths: each point moves with its parent, along the skeleton's own segment direction.
    new = {k: v.copy() for k, v in ref.items()}
    root = ref['root']
    for k in ('chest', 'neck', 'head'):
        new[k] = root + body.trunk_scale * (ref[k] - root)
    for s in ('l', 'r'):
        new[f'{s}_shoulder'] = root + body.trunk_scale * (ref[f'{s}_shoulder'] - root)
        new[f'{s}_knee'] = new[f'{s}_hip'] + body.thigh_scale * (ref[f'{s}_knee'] - ref[f'{s}_hip'])
        new[f'{s}_ankle'] = new[f'{s}_knee'] + body.shank_scale * (ref[f'{s}_ankle'] - ref[f'{s}_knee'])
        for n in ('heel', 'toe'):
            new[f'{s}_{n}'] = new[f'{s}_ankle'] + (ref[f'{s}_{n}'] - ref[f'{s}_ankle'])
        new[f'{s}_elbow'] = new[f'{s}_shoulder'] + body.upper_arm_scale * (ref[f'{s}_elbow'] - ref[f'{s}_shoulder'])
        new[f'{s}_wrist'] = new[f'{s}_elbow'] + body.forearm_scale * (ref[f'{s}_wrist'] - ref[f'{s}_elbow'])
    # Standing height (about): the head centre's median height above the lower sole, plus the head radius.
    _, low_new = _soles(new)
    head_centre = float(np.median(new['head'][:, 2] - low_new.min(axis=1)))
    scale = (body.height_m - body.head_radius_m) / head_centre
    ref = {k: v * scale for k, v in ref.items()}
    new = {k: v * scale for k, v in new.items()}
    # Re-plant: the foot on the floor stays where the capture put it (weights by which sole is lower).
    mid_ref, low_ref = _soles(ref)
    mid_new, low_new = _soles(new)
    w_l = 1.0 / (1.0 + np.exp(np.clip((low_ref[:, 0] - low_ref[:, 1]) / 0.01, -50, 50)))
    w = np.stack([w_l, 1.0 - w_l], axis=1)[:, :, None]
    shift = np.zeros((len(heading), 3))
    shift[:, :2] = np.sum(w * (mid_ref - mid_new)[:, :, :2], axis=1)
    shift[:, 2] = low_ref.min(axis=1) - low_new.min(axis=1)
    new = {k: v + shift for k, v in new.items()}
    # Floor at z = 0 (the capture's floor level), depth and start.
    _, low = _soles(new)
    floor = float(np.percentile(low.min(axis=1), 5))
    off = np.array([0.0, float(depth_y_m) - float(np.mean(new['root'][:, 1])), -floor])
    off[0] = -0.5 * float(new['root'][0, 0] + new['root'][-1, 0]) if start_x_m is None else \
        float(start_x_m) - float(new['root'][0, 0])
    new = {k: v + off for k, v in new.items()}
    return CapsuleWalk(points=new, heading=heading, angles=sagittal_angles(new, heading), fps=float(walk.fps),
                       body=body, source=getattr(walk, 'source', ''))


# ------------------------------------------------------------------------------------------------------
# Ground truth of the walk (floor contacts)


def contacts(cw: CapsuleWalk, *, contact_m: float = CONTACT_M) -> np.ndarray:
    """(N, 2) bool: left / right foot on the floor (lowest sole point within ``contact_m``)."""
    _, low = _soles(cw.points)
    return low < contact_m


def _runs(flag: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) inclusive of each run of True."""
    out, start = [], None
    for i, f in enumerate(flag):
        if f and start is None:
            start = i
        if not f and start is not None:
            out.append((start, i - 1))
            start = None
    if start is not None:
        out.append((start, len(flag) - 1))
    return out


def key_frames(cw: CapsuleWalk, *, contact_m: float = CONTACT_M) -> tuple[list[int], list[int]]:
    """Key frames (maximal ankle separation along the heading in each double-support interval) and the
    don't-care ones (intervals cut by the first or last frame, whose maximum may lie outside)."""
    c = contacts(cw, contact_m=contact_m)
    h = np.stack([np.cos(cw.heading), np.sin(cw.heading)], axis=1)
    sep = np.abs(np.einsum('ij,ij->i', (cw.points['l_ankle'] - cw.points['r_ankle'])[:, :2], h))
    keys: list[int] = []
    dontcare: list[int] = []
    n = cw.n_frames
    for a, b in _runs(c[:, 0] & c[:, 1]):
        k = a + int(np.argmax(sep[a:b + 1]))
        (dontcare if a == 0 or b == n - 1 else keys).append(k)
    return keys, dontcare


def footprints(cw: CapsuleWalk, camera: CameraModel, *, contact_m: float = CONTACT_M) -> list[dict]:
    """One per single-support stance not cut by the sequence ends: ``frame`` (its middle), ``x, y`` (px: the
    stance sole midpoint projected on the floor) and ``foot`` ('l' / 'r')."""
    c = contacts(cw, contact_m=contact_m)
    mid, _ = _soles(cw.points)
    out = []
    n = cw.n_frames
    for k, side in enumerate(('l', 'r')):
        single = c[:, k] & ~c[:, 1 - k]
        for a, b in _runs(single):
            if a == 0 or b == n - 1:
                continue
            f = (a + b) // 2
            p = np.array([mid[f, k, 0], mid[f, k, 1], 0.0])
            uv, _ = camera.project(p)
            out.append({'frame': int(f), 'x': round(float(uv[0]), 2), 'y': round(float(uv[1]), 2), 'foot': side})
    return sorted(out, key=lambda d: d['frame'])


# ------------------------------------------------------------------------------------------------------
# Drawing


def make_background(camera: CameraModel, *, rng_seed: int = 0, tile_m: float = 0.6) -> np.ndarray:
    """A static scene: a wall of random panels with fine texture above the horizon, a tiled floor below."""
    rng = np.random.default_rng(rng_seed)
    H, W = camera.height, camera.width
    v, u = np.mgrid[0:H, 0:W]
    uv = np.stack([u + 0.5, v + 0.5], axis=-1).astype(float)
    floor = camera.floor_point(uv)
    on_floor = np.isfinite(floor[..., 0]) & (floor[..., 1] < 12.0)
    fine = cv2.GaussianBlur(rng.normal(0, 1, (H, W)).astype(np.float32), (0, 0), 1.2)
    coarse = cv2.resize(rng.uniform(0, 1, (H // 16 + 1, W // 16 + 1)).astype(np.float32), (W, H),
                        interpolation=cv2.INTER_CUBIC)
    img = np.empty((H, W, 3), np.float32)
    img[:] = np.array([185.0, 175.0, 160.0]) * (0.75 + 0.4 * coarse[..., None])
    for _ in range(max(6, W // 40)):  # panels and posters on the wall
        x0, y0 = int(rng.integers(0, W)), int(rng.integers(0, max(1, H // 2)))
        w, h = int(rng.integers(W // 30, W // 6)), int(rng.integers(H // 20, H // 4))
        col = rng.uniform(40, 230, 3).tolist()
        cv2.rectangle(img, (x0, y0), (x0 + w, y0 + h), col, -1)
        cv2.rectangle(img, (x0, y0), (x0 + w, y0 + h), [c * 0.5 for c in col], 1)
    fx, fy = floor[..., 0], floor[..., 1]
    with np.errstate(invalid='ignore'):
        tile = (np.floor(fx / tile_m) + np.floor(fy / tile_m)) % 2 == 0
        grout = (np.abs((fx / tile_m) % 1 - 0.5) > 0.48) | (np.abs((fy / tile_m) % 1 - 0.5) > 0.48)
    fl = np.where(tile[..., None], np.array([150.0, 160.0, 170.0]), np.array([120.0, 125.0, 135.0]))
    fl = np.where(grout[..., None], fl * 0.6, fl)
    img[on_floor] = fl[on_floor] * (0.9 + 0.2 * coarse[on_floor][:, None])
    img += 12.0 * fine[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def _capsule_polygon(uv1: np.ndarray, r1: float, uv2: np.ndarray, r2: float, n: int = 24) -> np.ndarray:
    """Convex hull (px) of two discs: a tapered capsule."""
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t)], axis=1)
    pts = np.concatenate([uv1 + r1 * ring, uv2 + r2 * ring])
    return cv2.convexHull(np.round(pts * 8).astype(np.int32))


@dataclass
class _Part:
    depth: float  # sort key: drawn far to near
    polygon: np.ndarray  # (M, 1, 2) int32 at 1/8 px
    colour: np.ndarray
    stripes: float = 0.0  # stripe period (px), 0 = plain
    anchor: np.ndarray | None = None  # (2,) px: the part's proximal end, where its stripes start
    axis: np.ndarray | None = None  # (2,) unit vector along the part (px), so the stripes move with it


def _parts(cw: CapsuleWalk, camera: CameraModel, i: int) -> list[_Part]:
    b, P = cw.body, {k: v[i] for k, v in cw.points.items()}
    fx = float(camera.K[0, 0])
    near = 'l' if P['l_hip'][1] < P['r_hip'][1] else 'r'
    parts: list[_Part] = []

    def add(p1, p2, r1, r2, colour, layer, stripes=0.0):
        (uv, z) = camera.project(np.stack([p1, p2]))
        if np.any(z <= 0.05):
            return
        poly = _capsule_polygon(uv[0], fx * r1 / z[0], uv[1], fx * r2 / z[1])
        d = uv[1] - uv[0]
        axis = d / max(float(np.hypot(*d)), 1e-9)
        parts.append(_Part(layer, poly, np.asarray(colour, float), stripes, uv[0], axis))

    for s in ('l', 'r'):
        dim = 1.0 if s == near else 0.6
        leg, arm = (3.0 if s == near else 0.0), (4.0 if s == near else -1.0)
        tr, sh = np.array(b.trousers) * dim, np.array(b.shoes) * dim
        add(P[f'{s}_hip'], P[f'{s}_knee'], *b.thigh_radius_m, tr, leg, stripes=0.0)
        add(P[f'{s}_knee'], P[f'{s}_ankle'], b.shank_radius_m[0], b.shank_radius_m[1], tr, leg + 0.1)
        add(P[f'{s}_heel'] + [0, 0, b.foot_radius_m], P[f'{s}_toe'] + [0, 0, b.foot_radius_m * 0.7],
            b.foot_radius_m, b.foot_radius_m * 0.7, sh, leg + 0.2)
        sleeve = np.array(b.shirt if b.sleeves else b.skin) * dim
        add(P[f'{s}_shoulder'], P[f'{s}_elbow'], *b.upper_arm_radius_m, sleeve, arm, stripes=9.0 if b.sleeves else 0)
        add(P[f'{s}_elbow'], P[f'{s}_wrist'], *b.forearm_radius_m, np.array(b.skin) * dim, arm + 0.1)
    axis = P['neck'] - P['root']
    axis_u = axis / max(np.linalg.norm(axis), 1e-9)
    bottom = P['root'] - b.torso_below_hips_m * axis_u
    top = P['neck'] - 0.5 * b.chest_depth_m / 2 * axis_u
    add(bottom, top, b.pelvis_depth_m / 2, b.chest_depth_m / 2, b.shirt, 2.0, stripes=11.0)
    add(P['neck'], P['head'], b.neck_radius_m, b.neck_radius_m, b.skin, 1.9)
    uv, z = camera.project(P['head'])
    if z > 0.05:
        r = fx * b.head_radius_m / z
        t = np.linspace(0, 2 * math.pi, 40, endpoint=False)
        ring = np.stack([np.cos(t), np.sin(t)], axis=1)
        parts.append(_Part(2.2, cv2.convexHull(np.round((uv + r * ring) * 8).astype(np.int32)),
                           np.asarray(b.skin, float)))
        hair = np.concatenate([uv + r * ring[ring[:, 1] <= 0.15], uv + 1.02 * r * ring[ring[:, 1] <= 0.15]])
        parts.append(_Part(2.3, cv2.convexHull(np.round(hair * 8).astype(np.int32)), np.asarray(b.hair, float)))
    return sorted(parts, key=lambda p: p.depth)


def render_capsule_frames(cw: CapsuleWalk, camera: CameraModel, *, rng_seed: int = 0, noise_sigma: float = 2.0,
                          background: np.ndarray | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Draw every frame: ``(bgr uint8 (H, W, 3), mask bool (H, W))``, the mask the exact union of the parts.

    ``background`` defaults to :func:`make_background` (seeded by ``rng_seed``); ``noise_sigma`` is the
    Gaussian pixel noise (grey levels) added to the colour frame, not to the mask.
    """
    rng = np.random.default_rng(rng_seed + 1)
    H, W = camera.height, camera.width
    bg = make_background(camera, rng_seed=rng_seed) if background is None else np.asarray(background)
    if bg.shape != (H, W, 3) or bg.dtype != np.uint8:
        msg = f'background must be a ({H}, {W}, 3) uint8 array, got {bg.shape} {bg.dtype}'
        raise ValueError(msg)
    v, u = np.mgrid[0:H, 0:W]
    for i in range(cw.n_frames):
        img = bg.astype(np.float32)
        mask = np.zeros((H, W), np.uint8)
        for part in _parts(cw, camera, i):
            x, y, w, h = cv2.boundingRect(part.polygon // 8)
            x0, y0, x1, y1 = max(0, x - 1), max(0, y - 1), min(W, x + w + 2), min(H, y + h + 2)
            if x1 <= x0 or y1 <= y0:
                continue
            pm = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.fillConvexPoly(pm, part.polygon - np.array([x0 * 8, y0 * 8], np.int32), 1, cv2.LINE_8, 3)
            sel = pm.astype(bool)
            col = np.broadcast_to(part.colour, (y1 - y0, x1 - x0, 3)).astype(np.float32)
            if part.stripes:  # diagonal stripes fixed on the part
                assert part.anchor is not None and part.axis is not None  # add() gives a striped part both
                du, dv = u[y0:y1, x0:x1] - part.anchor[0], v[y0:y1, x0:x1] - part.anchor[1]
                ax, ay = part.axis
                t = (du * ax + dv * ay) + 0.6 * (-du * ay + dv * ax)
                band = ((t / part.stripes) % 1.0) < 0.35
                col = np.where(band[..., None], col * 0.75, col)
            shade = 0.85 + 0.3 * np.linspace(1, 0, y1 - y0, dtype=np.float32)[:, None, None]
            region = img[y0:y1, x0:x1]
            region[sel] = (col * shade)[sel]
            mask[y0:y1, x0:x1] |= pm
        if noise_sigma > 0:
            img += rng.normal(0.0, noise_sigma, img.shape).astype(np.float32)
        yield np.clip(img, 0, 255).astype(np.uint8), mask.astype(bool)
