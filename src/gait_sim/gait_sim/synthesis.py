"""Ground-truth synthetic walks (poses, phases, key frames, footprints) and their rendered colour frames.

A walk follows the scaled normative curves at a constant cadence. The stance (pivot) foot is the right
one for phase in [0, 0.5) and the left one for [0.5, 1): it is planted at a fixed footprint in x/y,
the torso position follows from it (:func:`gait_fitter.kinematics.place_on_foot`, the paper's Fig. 7),
and at each key frame (phase 0 or 0.5: heel strike of the leading foot, double support) the leading
foot becomes the new pivot at the place where it touched down. The walker therefore progresses
steadily without any foot sliding in x/y while planted.

Height: with the default ``ground_contact='lowest'`` the torso height is set so the lower of the two
soles is on the floor. The model has no ankle DOF, so near the end of a stance the stance foot rises
(up to ~2-3 cm for kappa = 1, like a heel rise) while the leading foot touches down a few hundredths of
a cycle before the key frame; the torso height stays continuous. ``ground_contact='stance'`` keeps the
stance sole exactly at z = 0 instead (then the torso height jumps by ~2 cm at each key frame and the
touching-down foot dips below the floor just before it).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from gait_common.camera import CameraModel
from gait_fitter.body import PART_NAMES, BodyShape
from gait_fitter.fitdata import FootprintInfo
from gait_fitter.kinematics import forward_kinematics, place_on_foot, sole_offsets
from gait_fitter.motion import MotionModel
from gait_fitter.render import SilhouetteRenderer

#: Default cadence of an adult at spontaneous speed (steps per minute).
DEFAULT_CADENCE = 110.0


@dataclass(frozen=True, eq=False)
class Footprint:
    """One planted foot.

    Attributes
    ----------
    side : str
        ``'l'`` or ``'r'``.
    xy : (2,) array
        Ground position of the sole point (below the ankle) (m).
    first_frame, last_frame : int
        Frames (inclusive) during which this foot is the stance foot; -1/-1 if no frame falls inside.
    start_phase, end_phase : float
        Gait phase (cycles, unwrapped) at which it becomes / stops being the pivot (key frames).
    """

    side: str
    xy: np.ndarray
    first_frame: int
    last_frame: int
    start_phase: float
    end_phase: float


@dataclass(frozen=True, eq=False)
class SyntheticWalk:
    """A synthetic walk with its ground truth.

    Attributes
    ----------
    poses : (N, 12) array
        Poses in :data:`gait_common.names.JOINT_NAMES` order (m, rad).
    phases : (N,) array
        Unwrapped gait phase of each frame (cycles; ``phase % 1``: 0 = right heel strike).
    times : (N,) array
        Frame times from the first frame (s).
    fps : float
    half_period_s : float
        Time between consecutive key frames (s).
    key_frame_indices : (K,) int array
        Frame nearest each key instant (phase a multiple of 0.5) inside the walk.
    key_frame_phases : (K,) array
        Exact phase of each key instant (multiples of 0.5).
    key_frame_sides : (K,) array of str
        Leading (heel-striking) side at each key frame: ``'r'`` at phase 0, ``'l'`` at 0.5.
    stance_side : (N,) array of str
        Pivot foot of each frame.
    footprints : tuple of Footprint
        In order of time.
    body : BodyShape
    motion : MotionModel
    scales : dict
        ``kappa``, ``knee_scale``, ``shoulder_scale``, ``elbow_scale``.
    direction : int
        +1 walking toward +x (image right), -1 toward -x.
    """

    poses: np.ndarray
    phases: np.ndarray
    times: np.ndarray
    fps: float
    half_period_s: float
    key_frame_indices: np.ndarray
    key_frame_phases: np.ndarray
    key_frame_sides: np.ndarray
    stance_side: np.ndarray
    footprints: tuple[Footprint, ...]
    body: BodyShape
    motion: MotionModel
    scales: dict
    direction: int

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.poses.shape[0])

    @property
    def speed_mps(self) -> float:
        """Mean walking speed (m/s) over the walk."""
        if self.n_frames < 2:
            return 0.0
        return float(abs(self.poses[-1, 0] - self.poses[0, 0]) / (self.times[-1] - self.times[0]))

    def footprint_infos(self, camera: CameraModel, *, min_frames: int = 5,
                        shift: dict[int, float] | None = None) -> list[FootprintInfo]:
        """The walk's contacts as the key-frame stage reports footprints: each one inside the walk and static
        for at least ``min_frames`` frames, its mid-stance frame as the peak, its floor point projected through
        ``camera``; ``shift`` moves the n-th reported one along x (m)."""
        stamps = (self.times * 1e9).astype(np.int64)
        out: list[FootprintInfo] = []
        for f in self.footprints:
            if f.first_frame < 0 or f.last_frame - f.first_frame < min_frames - 1:
                continue
            xy = np.array(f.xy, float) + np.array([(shift or {}).get(len(out), 0.0), 0.0])
            uv, _ = camera.project(np.r_[xy, 0.0])
            peak = (f.first_frame + f.last_frame) // 2
            out.append(FootprintInfo(peak, int(stamps[peak]), (float(uv[0]), float(uv[1])), f.first_frame,
                                     f.last_frame, (float(xy[0]), float(xy[1]))))
        return out


def _positive(name: str, v: float) -> float:
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        msg = f'{name} must be finite and > 0, got {v}'
        raise ValueError(msg)
    return v


def synthesize_walk(*, n_frames: int, fps: float = 25.0, height_m: float = 1.75,
                    cadence_steps_per_min: float | None = None, half_period_s: float | None = None,
                    kappa: float = 1.0, knee_scale: float = 1.0, shoulder_scale: float = 1.0,
                    elbow_scale: float = 1.0, shoulder_offset_deg: float = 0.0, direction: int = 1,
                    start_x_m: float | None = None, depth_y_m: float = 4.0, start_phase: float = 0.0, ground_contact: str = 'lowest',
                    motion: MotionModel | None = None, body: BodyShape | None = None) -> SyntheticWalk:
    """Synthesise a lateral walk along the ground x axis with known joint angles.

    Parameters
    ----------
    n_frames : int
        Number of frames (>= 1).
    fps : float
        Frame rate (Hz).
    height_m : float
        Walker height (m); ignored when ``body`` is given.
    cadence_steps_per_min, half_period_s : float, optional
        Walking rhythm, one or the other (a step = half a gait cycle = ``60 / cadence`` s). Default
        :data:`DEFAULT_CADENCE`.
    kappa, knee_scale, shoulder_scale, elbow_scale : float
        Scales of the motion curves (about zero; see :mod:`gait_fitter.motion`).
    shoulder_offset_deg : float
        Added to both shoulder angles after scaling (degrees; + = arms carried further forward).
    direction : {1, -1}
        +1 walks toward +x (image right, yaw 0), -1 toward -x (yaw pi).
    start_x_m : float, optional
        Torso x at the first frame (m). Default: the walk is centred on x = 0.
    depth_y_m : float
        Ground y of the walker's mid-sagittal plane (distance from the camera) (m).
    start_phase : float
        Gait phase of the first frame (cycles).
    ground_contact : {'lowest', 'stance'}
        How the torso height is set (see the module docstring).
    motion : MotionModel, optional
        Default :meth:`MotionModel.default`.
    body : BodyShape, optional
        Default ``BodyShape.from_height(height_m)``.

    Returns
    -------
    SyntheticWalk
    """
    n = int(n_frames)
    if n < 1:
        msg = f'n_frames must be >= 1, got {n_frames}'
        raise ValueError(msg)
    fps = _positive('fps', fps)
    if direction not in (1, -1):
        msg = f'direction must be +1 or -1, got {direction}'
        raise ValueError(msg)
    if ground_contact not in ('lowest', 'stance'):
        msg = f"ground_contact must be 'lowest' or 'stance', got {ground_contact!r}"
        raise ValueError(msg)
    if cadence_steps_per_min is not None and half_period_s is not None:
        msg = 'give cadence_steps_per_min or half_period_s, not both'
        raise ValueError(msg)
    if half_period_s is None:
        cadence = _positive('cadence_steps_per_min',
                            DEFAULT_CADENCE if cadence_steps_per_min is None else cadence_steps_per_min)
        half_period_s = 60.0 / cadence
    half = _positive('half_period_s', half_period_s)
    for name, v in (('kappa', kappa), ('knee_scale', knee_scale), ('shoulder_scale', shoulder_scale),
                    ('elbow_scale', elbow_scale), ('shoulder_offset_deg', shoulder_offset_deg)):
        if not math.isfinite(v):
            msg = f'{name} must be finite, got {v}'
            raise ValueError(msg)
    motion = motion or MotionModel.default()
    body = body or BodyShape.from_height(height_m)
    scales = dict(hip_scale=kappa, knee_scale=knee_scale, shoulder_scale=shoulder_scale, elbow_scale=elbow_scale,
                  shoulder_offset=math.radians(shoulder_offset_deg))
    yaw = 0.0 if direction == 1 else math.pi
    fwd = np.array([math.cos(yaw), math.sin(yaw)])
    left = np.array([-fwd[1], fwd[0]])

    times = np.arange(n) / fps
    phases = float(start_phase) + times / (2.0 * half)
    angles = motion.angles(phases, **scales)
    seg = np.floor(phases * 2.0 + 1e-9).astype(int)  # half-cycle index; even = right stance
    stance = np.where(seg % 2 == 0, 'r', 'l')

    # Footprints: the first pivot is placed at the origin and the chain is carried forward key by key.
    footprints_xy: dict[int, np.ndarray] = {}
    j0, j1 = int(seg[0]), int(seg[-1])
    side_of = {True: 'r', False: 'l'}
    first = side_of[j0 % 2 == 0]
    footprints_xy[j0] = (body.hip_width_m / 2) * left * (1 if first == 'l' else -1) + np.array([0.0, 0.0])
    for j in range(j0 + 1, j1 + 1):
        old, new = side_of[(j - 1) % 2 == 0], side_of[j % 2 == 0]
        a_key = motion.angles(j / 2.0, **scales)
        root = place_on_foot(a_key, body, stance_side=old, foot_xy=footprints_xy[j - 1], yaw=yaw)
        off = sole_offsets(a_key, body)[0 if new == 'l' else 1]
        footprints_xy[j] = root[:2] + off[0] * fwd + off[1] * left

    foot_xy = np.array([footprints_xy[int(j)] for j in seg])
    xyz = place_on_foot(angles, body, stance_side=stance, foot_xy=foot_xy, yaw=yaw)
    if ground_contact == 'lowest':
        xyz[:, 2] = -sole_offsets(angles, body)[:, :, 2].min(axis=1)
    # Shift: depth and start position (a rigid translation keeps every footprint planted).
    shift = np.array([0.0, depth_y_m - float(xyz[0, 1] - 0.0)])
    shift[1] = depth_y_m - float(np.mean(xyz[:, 1]))
    if start_x_m is None:
        shift[0] = -0.5 * (xyz[0, 0] + xyz[-1, 0])
    else:
        shift[0] = float(start_x_m) - xyz[0, 0]
    xyz[:, :2] += shift
    poses = np.column_stack([xyz, np.full(n, yaw), angles])

    prints = []
    for j in range(j0, j1 + 1):
        frames = np.nonzero(seg == j)[0]
        prints.append(Footprint(side=side_of[j % 2 == 0], xy=footprints_xy[j] + shift,
                                first_frame=int(frames[0]) if frames.size else -1,
                                last_frame=int(frames[-1]) if frames.size else -1,
                                start_phase=j / 2.0, end_phase=(j + 1) / 2.0))

    # Key instants inside the walk (including one exactly at the first or last frame).
    k_lo = math.ceil(phases[0] * 2 - 1e-9)
    k_hi = math.floor(phases[-1] * 2 + 1e-9)
    kp = np.arange(k_lo, k_hi + 1) / 2.0
    kidx = np.clip(np.rint((kp - phases[0]) * 2 * half * fps).astype(int), 0, n - 1)
    ksides = np.where(np.rint(kp * 2).astype(int) % 2 == 0, 'r', 'l')
    return SyntheticWalk(poses=poses, phases=phases, times=times, fps=fps, half_period_s=half,
                         key_frame_indices=kidx, key_frame_phases=kp, key_frame_sides=ksides,
                         stance_side=stance, footprints=tuple(prints), body=body, motion=motion,
                         scales={'kappa': kappa, 'knee_scale': knee_scale, 'shoulder_scale': shoulder_scale,
                                 'elbow_scale': elbow_scale, 'shoulder_offset_deg': shoulder_offset_deg},
                         direction=direction)


def fold_walk(walk: SyntheticWalk, band_m: float) -> tuple[SyntheticWalk, list[int]]:
    """The same walk folded into ``|x| <= band_m``: the walker turns on the spot and walks back.

    At the key frame (double support) before the next footprint would land beyond ``band_m`` from x = 0,
    the rest of the walk is mirrored about the midpoint of the two planted feet, so the walker turns with
    both feet where they are. A mirrored pose has the opposite heading and left and right exchanged.
    Returns the folded walk (poses and footprints; phases, times and key frames unchanged) and the frames
    at which the walker turns.
    """
    import dataclasses

    prints = walk.footprints
    seg = np.floor(walk.phases * 2 + 1e-9).astype(int)
    j0 = int(seg[0])
    maps: dict[int, tuple[float, float]] = {}
    sgn, off = 1.0, 0.0
    turns = []
    for k in range(len(prints)):
        if 1 <= k < len(prints) - 1 and abs(sgn * prints[k + 1].xy[0] + off) > band_m:
            mid = sgn * 0.5 * (prints[k].xy[0] + prints[k - 1].xy[0]) + off
            sgn, off = -sgn, 2 * mid - off
            turns.append(int(prints[k].first_frame))
        maps[j0 + k] = (sgn, off)
    poses = walk.poses.copy()
    swap = [1, 0, 3, 2, 5, 4, 7, 6]
    for i in range(walk.n_frames):
        sg, of = maps[int(seg[i])]
        poses[i, 0] = sg * walk.poses[i, 0] + of
        if sg < 0:
            poses[i, 3] = math.pi if walk.direction == 1 else 0.0
            poses[i, 4:] = walk.poses[i, 4:][swap]
    folded_prints = tuple(
        dataclasses.replace(fp, xy=np.array([maps[j0 + k][0] * fp.xy[0] + maps[j0 + k][1], fp.xy[1]]))
        for k, fp in enumerate(prints))
    return dataclasses.replace(walk, poses=poses, footprints=folded_prints), turns


# ------------------------------------------------------------------------------------------------------
# Rendering

#: Base BGR colour of each part (clothes / skin), in PART_NAMES order.
_PART_BGR = {
    'head': (60, 90, 150), 'neck': (120, 150, 200), 'thorax': (150, 60, 40), 'pelvis': (60, 50, 45),
    'upper_arm': (140, 70, 50), 'forearm': (120, 150, 200), 'hand': (110, 140, 195),
    'thigh': (70, 60, 55), 'shank': (80, 70, 60), 'foot': (30, 30, 30),
}


def _part_colour(name: str) -> np.ndarray:
    key = name[2:] if name[:2] in ('l_', 'r_') else name
    c = np.array(_PART_BGR[key], dtype=float)
    if name.startswith('l_'):
        c *= 0.8  # the far side a little darker
    return c


def make_background(camera: CameraModel, *, rng_seed: int = 0, wall_y_m: float = 8.0,
                    checker_m: float = 0.5) -> np.ndarray:
    """A static textured scene: a checker floor and a blotchy wall at ``y = wall_y_m``.

    Returns
    -------
    bgr : (H, W, 3) uint8 array
    """
    rng = np.random.default_rng(rng_seed)
    H, W = camera.height, camera.width
    v, u = np.mgrid[0:H, 0:W]
    uv = np.stack([u + 0.5, v + 0.5], axis=-1).astype(float)
    floor = camera.floor_point(uv)
    wall = camera.plane_point(uv, wall_y_m)
    on_floor = np.isfinite(floor[..., 1]) & (floor[..., 1] < wall_y_m)
    img = np.empty((H, W, 3), float)
    # Wall: a smooth random tint, a grid of mortar lines and random blotches (fixed in the image).
    noise = cv2.GaussianBlur(rng.uniform(0, 1, (H // 4 + 1, W // 4 + 1)).astype(np.float32), (0, 0), 2)
    noise = cv2.resize(noise, (W, H), interpolation=cv2.INTER_LINEAR)
    base = np.array([170.0, 185.0, 195.0])
    img[:] = base * (0.8 + 0.4 * noise[..., None])
    wx, wz = wall[..., 0], wall[..., 2]
    mortar = (np.abs(((wx / 0.6) % 1) - 0.5) > 0.47) | (np.abs(((wz / 0.3) % 1) - 0.5) > 0.45)
    img[mortar & ~on_floor] *= 0.6
    n_blob = max(8, (H * W) // 3000)
    for _ in range(n_blob):
        c = (int(rng.integers(0, W)), int(rng.integers(0, H)))
        r = int(rng.integers(2, max(3, W // 40)))
        col = rng.uniform(30, 230, 3).tolist()
        cv2.circle(img, c, r, col, -1, lineType=cv2.LINE_AA)
    # Floor: checker in ground coordinates (perspective corners), with a little noise.
    fx, fy = floor[..., 0], floor[..., 1]
    with np.errstate(invalid='ignore'):
        checker = ((np.floor(fx / checker_m) + np.floor(fy / checker_m)) % 2 == 0)
    floor_col = np.where(checker[..., None], np.array([200.0, 200.0, 205.0]), np.array([90.0, 95.0, 100.0]))
    img[on_floor] = floor_col[on_floor] * (0.9 + 0.2 * noise[on_floor][:, None])
    return np.clip(img, 0, 255).astype(np.uint8)


def render_frames(walk: SyntheticWalk, camera: CameraModel, *, textured: bool = True, rng_seed: int = 0,
                  dots_per_m2: float = 900.0, n_theta: int = 9, n_phi: int = 24,
                  background: np.ndarray | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Render a walk as colour frames with their exact silhouette masks.

    Parameters
    ----------
    walk : SyntheticWalk
    camera : CameraModel
    textured : bool
        Paint a static textured background and random dots fixed on the body (so corner features
        exist on the background and on the head/shoulders and move with the body). If False: uniform
        grey background and flat part colours.
    rng_seed : int
        Seed of the background and the body texture (the output is deterministic).
    dots_per_m2 : float
        Density of texture dots on the body surface.
    background : (H, W, 3) uint8 array, optional
        Use this static background instead of :func:`make_background`.

    Yields
    ------
    bgr : (H, W, 3) uint8 array
    mask : (H, W) bool array
        The walker's silhouette (same as ``SilhouetteRenderer.render``).
    """
    rng = np.random.default_rng(rng_seed)
    H, W = camera.height, camera.width
    if background is not None:
        bg = np.asarray(background)
        if bg.shape != (H, W, 3) or bg.dtype != np.uint8:
            msg = f'background must be a ({H}, {W}, 3) uint8 array, got {bg.shape} {bg.dtype}'
            raise ValueError(msg)
    elif textured:
        bg = make_background(camera, rng_seed=rng_seed)
    else:
        bg = np.full((H, W, 3), 128, np.uint8)
    renderer = SilhouetteRenderer(walk.body, camera, n_theta=n_theta, n_phi=n_phi)
    colours = np.array([_part_colour(p) for p in PART_NAMES])
    # Texture dots, fixed in part coordinates: (part, point, outward direction, colour).
    dots = []
    if textured:
        for k, part in enumerate(walk.body.parts):
            sq = part.shape
            area = 4 * math.pi * (((sq.a1 * sq.a2) ** 1.6 + (sq.a1 * sq.a3) ** 1.6 + (sq.a2 * sq.a3) ** 1.6) / 3) ** (1 / 1.6)
            m = max(6, int(area * dots_per_m2))
            # Area-uniform-ish sampling: uniform in sin(theta) and phi.
            th = np.arcsin(rng.uniform(-1, 1, m))
            ph = rng.uniform(-math.pi, math.pi, m)
            p = sq.surface_at(th, ph)
            normal = p / np.maximum(np.linalg.norm(p / [sq.a1, sq.a2, sq.a3], axis=1, keepdims=True), 1e-9)
            normal /= np.linalg.norm(normal, axis=1, keepdims=True)
            shade = rng.uniform(0.25, 1.9, m)
            dots.append((k, p, normal, shade))
    cam_centre = camera.centre
    radius = max(1, round(W / 400))
    for i in range(walk.n_frames):
        pose = walk.poses[i]
        labels = renderer.render_labels(pose)
        mask = labels > 0
        img = bg.copy()
        part_img = colours[np.maximum(labels.astype(int) - 1, 0)]
        if textured:
            # Gentle vertical shading so parts are not flat.
            part_img = part_img * (0.85 + 0.3 * np.linspace(1, 0, H)[:, None, None])
        img[mask] = np.clip(part_img[mask], 0, 255).astype(np.uint8)
        if dots:
            sk = forward_kinematics(pose, walk.body)
            for k, p, normal, shade in dots:
                T = sk.part_transforms[PART_NAMES[k]]
                pw = p @ T[:3, :3].T + T[:3, 3]
                nw = normal @ T[:3, :3].T
                facing = np.einsum('ij,ij->i', nw, cam_centre - pw) > 0
                if not facing.any():
                    continue
                uv, z = camera.project(pw[facing])
                cols = np.clip(colours[k] * shade[facing][:, None], 0, 255)
                for (u, v), c, d in zip(uv, cols, z, strict=True):
                    x, y = int(u), int(v)
                    if d <= 0 or not (0 <= x < W and 0 <= y < H) or labels[y, x] != k + 1:
                        continue
                    cv2.circle(img, (x, y), radius, c.tolist(), -1, lineType=cv2.LINE_8)
            img[~mask] = bg[~mask]  # dots never spill outside the silhouette
        yield img, mask
