"""DeepMimic motion capture -> 12-DOF walks with known joint angles, and their rendering as synthetic walks.

A DeepMimic motion file (``{"Loop": ..., "Frames": [[dt, root pos(3), root quat(4, w x y z), chest(4),
neck(4), R hip(4), R knee(1), R ankle(4), R shoulder(4), R elbow(1), L hip(4), ...], ...]}``) poses the
15-joint humanoid of its skeleton file (``humanoid3d.txt``: ``Skeleton/Joints`` with ``Parent`` ids and
the joint offsets ``AttachX/Y/Z`` in the parent frame; ``BodyDefs`` with the foot boxes). Spherical joints
carry a local quaternion, revolute ones (knees, elbows) an angle about their local z axis, fixed ones
(wrists) nothing. Forward kinematics: ``R_j = R_parent R_local``, ``p_j = p_parent + R_parent attach_j``.

Frames
------
DeepMimic: y up, x the walking direction and, from the skeleton, the *right* hip at ``+z``
(``right_hip.AttachZ = +0.085``): ``x (forward) x y (up) = z (right)``, a right-handed frame. Ours
(``gait_ground``, ``docs/design.md``): x forward, y the walker's *left*, z up. Hence

    ours = C theirs,   C = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]   (X = x, Y = -z, Z = y; det C = +1)

so their z goes to our -y, rotations map as ``C R C^T``, and a rotation about their +y by ``a`` is a yaw
of ``+a`` about our z. The DeepMimic floor is their ``y = 0`` (our z = 0). DeepMimic knees are negative
when flexed (a rotation about the lateral +z, the right-pointing axis, by a positive angle swings a
hanging segment forward, so hip flexion, shoulder flexion and elbow flexion are positive and knee
flexion negative).

Angles (our conventions, see :mod:`gait_fitter.kinematics`)
----------------------------------------------------------
Measured from the joint positions (so they hold whatever the chest rotation or the root tilt), in the
vertical plane through the walker's heading ``h = (cos yaw, sin yaw, 0)``: a segment ``v`` (proximal ->
distal) has the sagittal angle ``atan2(v . h, -v_z)`` from the downward world vertical, positive with
the distal end ahead. ``p_hip`` = thigh angle, ``knee`` = thigh - shank, ``p_shoulder`` = upper-arm
angle, ``elbow`` = forearm - upper arm (the model's shank is at ``p_hip - knee``, its forearm at
``p_shoulder + elbow``). These are the sagittal projections; the raw DeepMimic knee/elbow angles are
kept as :attr:`MocapWalk.knee_flexion` / :attr:`MocapWalk.elbow_flexion`.

Heading (``torso_yaw``): the pelvis (root) forward axis projected on the floor, low-passed. The
per-frame pelvis heading swings +-7 deg over a cycle in ``humanoid3d_walk.txt`` and even jumps by 7 deg
in the middle of the cycle (the file is two mirrored half cycles), so by default a looping file uses the
cycle's walking direction (the per-cycle root advance) and other files a centred moving circular mean of
the pelvis heading over ``heading_window_s`` (default :data:`DEFAULT_HEADING_WINDOW_S`, about a stride);
``heading_window_s=0`` gives the raw per-frame pelvis heading. The raw one is always in
:attr:`MocapWalk.pelvis_yaw`.

Looping (``"Loop": "wrap"``): one cycle is the frames ``0..N-2`` (the last frame closes the cycle, at the
cycle duration); repetition ``c`` adds ``c`` times the horizontal root advance ``root[N-1] - root[0]``
(x and z; DeepMimic's ``cKinCharacter::CalcCycleRootDelta``) and ``c`` cycle durations. The joint
rotations are not blended across the wrap (like DeepMimic).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gait_common.names import JOINT_NAMES
from gait_fitter.body import BodyShape
from gait_fitter.kinematics import place_on_foot, sole_offsets
from gait_fitter.motion import MotionModel
from gait_sim.synthesis import Footprint, SyntheticWalk

#: DeepMimic (y up, x forward, z right) -> gait_ground (x forward, y left, z up).
DEEPMIMIC_TO_GROUND = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: Skeleton file expected next to a motion file when none is given.
DEFAULT_SKELETON_NAME = 'humanoid3d.txt'
#: Window of the moving circular mean of the pelvis heading for non-looping files (s).
DEFAULT_HEADING_WINDOW_S = 1.2
#: DeepMimic joint names of the points used for our angles (``l_``/``r_`` -> ``left_``/``right_``).
_SIDE_JOINTS = ('hip', 'knee', 'ankle', 'shoulder', 'elbow', 'wrist')
#: Foot box of humanoid3d.txt (centre in the ankle frame, full size), used when BodyDefs lacks it (m).
_DEFAULT_FOOT_BOX = ((0.045, -0.0225, 0.0), (0.177, 0.055, 0.09))
_DOFS = {'spherical': 4, 'revolute': 1, 'fixed': 0}


# ------------------------------------------------------------------------------------------------------
# Quaternions


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` in ``w x y z`` order (normalised here)."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-9) or not np.all(np.isfinite(q)):
        msg = 'quaternions must be finite and non-zero'
        raise ValueError(msg)
    w, x, y, z = np.moveaxis(q / n, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def quat_from_axis_angle(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    """Quaternion ``(4,)`` (``w x y z``) of a rotation by ``angle`` (rad) about ``axis`` (any length)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * a])


def _slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Shortest-path spherical interpolation of quaternions ``(N, 4)`` at fractions ``u`` ``(N,)``."""
    q0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    d = np.einsum('ij,ij->i', q0, q1)
    q1 = np.where((d < 0)[:, None], -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    small = s < 1e-6
    s_safe = np.where(small, 1.0, s)
    w0 = np.where(small, 1 - u, np.sin((1 - u) * theta) / s_safe)
    w1 = np.where(small, u, np.sin(u * theta) / s_safe)
    out = w0[:, None] * q0 + w1[:, None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    R[..., 2, 2] = 1.0
    return R


def _wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


# ------------------------------------------------------------------------------------------------------
# Skeleton and forward kinematics


@dataclass(frozen=True, eq=False)
class DeepMimicSkeleton:
    """A DeepMimic character: joint tree, offsets and the foot / head bodies.

    Attributes
    ----------
    names : tuple of str
        Joint names in id order (``root``, ``chest``, ``neck``, ``right_hip``, ...).
    parents : (J,) int array
        Parent id of each joint (-1 for the root).
    types : tuple of str
        ``'none'`` (root), ``'spherical'``, ``'revolute'`` or ``'fixed'``.
    offsets : (J, 3) array
        Joint position in its parent's frame (``AttachX/Y/Z``, DeepMimic axes, m).
    foot_boxes : dict
        ``'left'``/``'right'`` -> ``(centre (3,), size (3,))`` of the foot box in the ankle frame (m).
    head_centre : (3,) array
        Head centre in the neck joint frame (the ``neck`` body's attach point, m).
    head_radius : float
        Radius of the head sphere (m).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    types: tuple[str, ...]
    offsets: np.ndarray
    foot_boxes: dict = field(repr=False)
    head_centre: np.ndarray = field(repr=False)
    head_radius: float = 0.1

    @property
    def index(self) -> dict[str, int]:
        """Joint id by name."""
        return {n: i for i, n in enumerate(self.names)}

    @property
    def frame_size(self) -> int:
        """Length of a pose vector without the leading ``dt`` (7 for the root plus each joint's DOFs)."""
        return 7 + sum(_DOFS[t] for t in self.types[1:])

    @classmethod
    def from_json(cls, data: dict) -> DeepMimicSkeleton:
        """Parse the ``{"Skeleton": {"Joints": [...]}, "BodyDefs": [...]}`` dictionary of a skeleton file."""
        try:
            joints = sorted(data['Skeleton']['Joints'], key=lambda j: int(j['ID']))
        except (KeyError, TypeError) as e:
            msg = f'not a DeepMimic skeleton (no Skeleton/Joints): {e}'
            raise ValueError(msg) from e
        ids = [int(j['ID']) for j in joints]
        if ids != list(range(len(joints))) or not joints:
            msg = f'skeleton joint ids must be 0..J-1, got {ids}'
            raise ValueError(msg)
        names = tuple(str(j['Name']) for j in joints)
        parents = np.array([int(j['Parent']) for j in joints])
        types = tuple(str(j['Type']) for j in joints)
        if parents[0] != -1 or np.any(parents[1:] < 0) or np.any(parents[1:] >= np.arange(1, len(joints))):
            msg = f'skeleton joints must list parents before children with the root first, got {parents.tolist()}'
            raise ValueError(msg)
        bad = [t for t in types[1:] if t not in _DOFS]
        if bad:
            msg = f'unsupported DeepMimic joint types {bad} (supported: {sorted(_DOFS)})'
            raise ValueError(msg)
        for j in joints:
            if any(abs(float(j.get(f'AttachTheta{a}', 0.0))) > 1e-9 for a in 'XYZ'):
                msg = f"joint {j['Name']!r} has a non-zero AttachTheta, which is not supported"
                raise ValueError(msg)
        offsets = np.array([[float(j['AttachX']), float(j['AttachY']), float(j['AttachZ'])] for j in joints])
        missing = [f'{s}_{n}' for s in ('left', 'right') for n in _SIDE_JOINTS if f'{s}_{n}' not in names]
        if missing:
            msg = f'skeleton lacks the joints {missing}'
            raise ValueError(msg)
        bodies = {str(b.get('Name')): b for b in data.get('BodyDefs', [])}
        boxes = {}
        for side in ('left', 'right'):
            b = bodies.get(f'{side}_ankle')
            if b is not None and b.get('Shape') == 'box':
                boxes[side] = (np.array([float(b['AttachX']), float(b['AttachY']), float(b['AttachZ'])]),
                               np.array([float(b['Param0']), float(b['Param1']), float(b['Param2'])]))
            else:
                boxes[side] = (np.array(_DEFAULT_FOOT_BOX[0]), np.array(_DEFAULT_FOOT_BOX[1]))
        nb = bodies.get('neck')
        if nb is not None:
            head_c = np.array([float(nb['AttachX']), float(nb['AttachY']), float(nb['AttachZ'])])
            head_r = float(nb.get('Param0', 0.2)) / 2
        else:
            head_c, head_r = np.zeros(3), 0.1
        return cls(names=names, parents=parents, types=types, offsets=offsets, foot_boxes=boxes,
                   head_centre=head_c, head_radius=head_r)

    @classmethod
    def load(cls, path: str | Path) -> DeepMimicSkeleton:
        """Read a skeleton file (e.g. ``humanoid3d.txt``)."""
        with open(path, encoding='utf-8') as f:
            return cls.from_json(json.load(f))

    def forward_kinematics(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and orientations, DeepMimic axes.

        Parameters
        ----------
        frames : (N, frame_size) array
            Pose vectors without ``dt``: root position, root quaternion, then each joint's DOFs in id
            order.

        Returns
        -------
        positions : (N, J, 3) array
            Joint positions (m).
        rotations : (N, J, 3, 3) array
            Joint frame -> world rotations.
        """
        F = np.atleast_2d(np.asarray(frames, dtype=float))
        if F.ndim != 2 or F.shape[1] != self.frame_size:
            msg = f'frames must have shape (N, {self.frame_size}), got {np.shape(frames)}'
            raise ValueError(msg)
        n, J = F.shape[0], len(self.names)
        pos = np.zeros((n, J, 3))
        rot = np.zeros((n, J, 3, 3))
        pos[:, 0] = F[:, 0:3]
        rot[:, 0] = quat_to_matrix(F[:, 3:7])
        k = 7
        for j in range(1, J):
            t, par = self.types[j], self.parents[j]
            if t == 'spherical':
                local = quat_to_matrix(F[:, k:k + 4])
            elif t == 'revolute':
                local = _rot_z(F[:, k])
            else:
                local = np.broadcast_to(np.eye(3), (n, 3, 3))
            k += _DOFS[t]
            rot[:, j] = rot[:, par] @ local
            pos[:, j] = pos[:, par] + rot[:, par] @ self.offsets[j]
        return pos, rot

    def dof_slices(self) -> dict[str, slice]:
        """Where each joint's DOFs sit in a pose vector without ``dt`` (root: position 0:3 and quaternion 3:7)."""
        out = {'root_pos': slice(0, 3), 'root': slice(3, 7)}
        k = 7
        for j in range(1, len(self.names)):
            d = _DOFS[self.types[j]]
            if d:
                out[self.names[j]] = slice(k, k + d)
            k += d
        return out


def identity_frame(skeleton: DeepMimicSkeleton, *, root_height_m: float = 0.85) -> np.ndarray:
    """A pose vector (without ``dt``) with every rotation at identity and the root at ``(0, h, 0)``."""
    f = np.zeros(skeleton.frame_size)
    f[1] = root_height_m
    for sl in skeleton.dof_slices().values():
        if sl.stop - sl.start == 4:
            f[sl.start] = 1.0
    return f


# ------------------------------------------------------------------------------------------------------
# The walk


@dataclass(frozen=True, eq=False)
class MocapWalk:
    """A motion-capture walk in the ground frame and the 12-DOF conventions.

    Attributes
    ----------
    times : (N,) array
        Frame times (s) from the first frame.
    poses : (N, 12) array
        :data:`gait_common.names.JOINT_NAMES` order: pelvis (root = hip-joint midpoint) position in the
        ground frame of the capture (m, DeepMimic's scale: hips ~0.85 m high), heading (rad, unwrapped,
        see the module docstring) and the sagittal limb angles (rad).
    points : dict of str to (N, 3) array
        Ground-frame points (m): ``root chest neck head`` and per side (``l_``/``r_``) ``hip knee ankle
        shoulder elbow wrist heel toe`` (heel / toe: the bottom back / front edge midpoints of the foot box).
    foot_heights : (N, 2) array
        Lowest corner of the left / right foot box above the floor (m).
    knee_flexion, elbow_flexion : (N, 2) array
        Raw DeepMimic revolute angles as flexion (+), left / right (rad): ``-knee``, ``+elbow``.
    pelvis_yaw : (N,) array
        Per-frame heading of the pelvis forward axis (rad, unwrapped).
    frames : (N, D) array
        DeepMimic pose vectors (no ``dt``; loop root offsets applied), for :func:`resample`.
    skeleton : DeepMimicSkeleton
    source : str
        File it came from.
    cycle_period_s : float or None
        Duration of one cycle of a looping file (s).
    """

    times: np.ndarray
    poses: np.ndarray
    points: dict = field(repr=False)
    foot_heights: np.ndarray = field(repr=False)
    knee_flexion: np.ndarray = field(repr=False)
    elbow_flexion: np.ndarray = field(repr=False)
    pelvis_yaw: np.ndarray = field(repr=False)
    frames: np.ndarray = field(repr=False)
    skeleton: DeepMimicSkeleton = field(repr=False)
    source: str = ''
    cycle_period_s: float | None = None

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.times.shape[0])

    @property
    def fps(self) -> float:
        """Frame rate (Hz) from the median frame spacing."""
        if self.n_frames < 2:
            return math.nan
        return float(1.0 / np.median(np.diff(self.times)))

    @property
    def angles(self) -> np.ndarray:
        """The 8 limb angles ``(N, 8)`` (:data:`gait_fitter.kinematics.ANGLE_NAMES` order, rad)."""
        return self.poses[:, 4:]

    def angle(self, name: str) -> np.ndarray:
        """One column of :attr:`poses` by joint name."""
        return self.poses[:, JOINT_NAMES.index(name)]


def _sagittal(v: np.ndarray, h: np.ndarray) -> np.ndarray:
    return np.arctan2(np.einsum('ij,ij->i', v, h), -v[:, 2])


def _circular_smooth(yaw: np.ndarray, times: np.ndarray, window_s: float) -> np.ndarray:
    """Centred moving circular mean of headings over ``window_s`` (truncated at the ends), unwrapped."""
    if window_s <= 0 or yaw.size < 2:
        return yaw.copy()
    c, s = np.cos(yaw), np.sin(yaw)
    lo = np.searchsorted(times, times - window_s / 2, side='left')
    hi = np.searchsorted(times, times + window_s / 2, side='right')
    cc = np.concatenate([[0.0], np.cumsum(c)])
    cs = np.concatenate([[0.0], np.cumsum(s)])
    out = np.arctan2(cs[hi] - cs[lo], cc[hi] - cc[lo])
    # Keep the raw unwrapped branch.
    return yaw + _wrap(out - yaw)


def _analyse(frames: np.ndarray, times: np.ndarray, skeleton: DeepMimicSkeleton, *, heading: np.ndarray | None,
             heading_window_s: float, source: str, cycle_period_s: float | None) -> MocapWalk:
    pos, rot = skeleton.forward_kinematics(frames)
    C = DEEPMIMIC_TO_GROUND
    P = pos @ C.T
    Rg = C @ rot @ C.T
    idx = skeleton.index
    pts: dict[str, np.ndarray] = {'root': P[:, 0].copy()}
    for name in ('chest', 'neck'):
        if name in idx:
            pts[name] = P[:, idx[name]].copy()
    if 'neck' in idx:
        pts['head'] = P[:, idx['neck']] + Rg[:, idx['neck']] @ (C @ skeleton.head_centre)
    foot_h = np.empty((frames.shape[0], 2))
    for k, (s, side) in enumerate((('l', 'left'), ('r', 'right'))):
        for n in _SIDE_JOINTS:
            pts[f'{s}_{n}'] = P[:, idx[f'{side}_{n}']].copy()
        a = idx[f'{side}_ankle']
        centre, size = skeleton.foot_boxes[side]
        half = size / 2
        corners = np.array([centre + half * np.array([i, j, m]) for i in (-1, 1) for j in (-1, 1) for m in (-1, 1)])
        cw = P[:, a, None, :] + np.einsum('nij,kj->nki', Rg[:, a], corners @ C.T)
        foot_h[:, k] = cw[..., 2].min(axis=1)
        bottom = centre[1] - half[1]
        for nm, x in (('heel', centre[0] - half[0]), ('toe', centre[0] + half[0])):
            pts[f'{s}_{nm}'] = P[:, a] + Rg[:, a] @ (C @ np.array([x, bottom, centre[2]]))
    fwd = Rg[:, 0, :, 0]
    pelvis_yaw = np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))
    if heading is None:
        heading = _circular_smooth(pelvis_yaw, times, heading_window_s)
    heading = np.asarray(heading, dtype=float)
    h = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)], axis=1)
    poses = np.empty((frames.shape[0], 12))
    poses[:, 0:3] = pts['root']
    poses[:, 3] = heading
    J = {n: i for i, n in enumerate(JOINT_NAMES)}
    for s in ('l', 'r'):
        thigh = _sagittal(pts[f'{s}_knee'] - pts[f'{s}_hip'], h)
        shank = _sagittal(pts[f'{s}_ankle'] - pts[f'{s}_knee'], h)
        upper = _sagittal(pts[f'{s}_elbow'] - pts[f'{s}_shoulder'], h)
        fore = _sagittal(pts[f'{s}_wrist'] - pts[f'{s}_elbow'], h)
        poses[:, J[f'{s}_p_hip']] = thigh
        poses[:, J[f'{s}_knee']] = _wrap(thigh - shank)
        poses[:, J[f'{s}_p_shoulder']] = upper
        poses[:, J[f'{s}_elbow']] = _wrap(fore - upper)
    sl = skeleton.dof_slices()
    knee = np.column_stack([-frames[:, sl[f'{side}_knee']][:, 0] for side in ('left', 'right')])
    elbow = np.column_stack([frames[:, sl[f'{side}_elbow']][:, 0] for side in ('left', 'right')])
    return MocapWalk(times=np.asarray(times, dtype=float), poses=poses, points=pts, foot_heights=foot_h,
                     knee_flexion=knee, elbow_flexion=elbow, pelvis_yaw=pelvis_yaw, frames=frames,
                     skeleton=skeleton, source=source, cycle_period_s=cycle_period_s)


def walk_from_frames(frames: np.ndarray, skeleton: DeepMimicSkeleton, *, dt: float | np.ndarray,
                     heading_window_s: float = DEFAULT_HEADING_WINDOW_S, heading: np.ndarray | None = None,
                     source: str = '') -> MocapWalk:
    """Build a :class:`MocapWalk` from DeepMimic pose vectors (no ``dt`` column).

    Parameters
    ----------
    frames : (N, D) array
        Pose vectors in the skeleton's layout.
    skeleton : DeepMimicSkeleton
    dt : float or (N,) array
        Frame spacing (s); an array gives each frame's duration (``times = cumsum`` of the previous ones).
    heading_window_s : float
        Moving-mean window of the pelvis heading (s); 0 for the raw per-frame heading.
    heading : (N,) array, optional
        Use this heading (rad) instead.
    source : str
        Label of the data.
    """
    F = np.atleast_2d(np.asarray(frames, dtype=float))
    n = F.shape[0]
    d = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    times = np.concatenate([[0.0], np.cumsum(d[:-1])])
    return _analyse(F, times, skeleton, heading=heading, heading_window_s=float(heading_window_s),
                    source=source, cycle_period_s=None)


def load_deepmimic(path: str | Path, *, loop_cycles: int = 1, skeleton: DeepMimicSkeleton | str | Path | None = None,
                   heading_window_s: float | None = None) -> MocapWalk:
    """Load a DeepMimic motion file as a :class:`MocapWalk`.

    Parameters
    ----------
    path : str or Path
        Motion file (``{"Loop": ..., "Frames": [[dt, ...], ...]}``).
    loop_cycles : int
        Repetitions of a looping (``"Loop": "wrap"``) file (>= 1); see the module docstring. The result has
        ``loop_cycles * (N - 1) + 1`` frames. Must be 1 for a non-looping file.
    skeleton : DeepMimicSkeleton or path, optional
        Default: ``humanoid3d.txt`` next to the motion file.
    heading_window_s : float, optional
        Heading low-pass window (s); 0 = raw pelvis heading. Default: the cycle's walking direction for a
        looping file, :data:`DEFAULT_HEADING_WINDOW_S` otherwise.

    Returns
    -------
    MocapWalk
    """
    path = Path(path)
    if skeleton is None:
        skeleton = path.with_name(DEFAULT_SKELETON_NAME)
    if not isinstance(skeleton, DeepMimicSkeleton):
        skeleton = DeepMimicSkeleton.load(skeleton)
    with open(path, encoding='utf-8') as f:
        data = json.load(f)
    try:
        raw = np.asarray(data['Frames'], dtype=float)
    except (KeyError, TypeError, ValueError) as e:
        msg = f'{path}: not a DeepMimic motion file (Frames): {e}'
        raise ValueError(msg) from e
    if raw.ndim != 2 or raw.shape[1] != skeleton.frame_size + 1 or raw.shape[0] < 2:
        msg = (f'{path}: frames must be (N >= 2, {skeleton.frame_size + 1}) for this skeleton, '
               f'got {raw.shape}')
        raise ValueError(msg)
    if not np.all(np.isfinite(raw)) or np.any(raw[:-1, 0] <= 0):
        msg = f'{path}: frames must be finite with positive dt (except the last frame)'
        raise ValueError(msg)
    cycles = int(loop_cycles)
    loop = str(data.get('Loop', 'none'))
    if cycles < 1 or (cycles > 1 and loop != 'wrap'):
        msg = f"loop_cycles must be >= 1, and 1 unless the file loops ('wrap'); got {loop_cycles} for Loop={loop!r}"
        raise ValueError(msg)
    dt = raw[:, 0]
    F = raw[:, 1:]
    period = float(np.sum(dt[:-1]))
    heading = None
    if loop == 'wrap':
        delta = F[-1, 0:3] - F[0, 0:3]
        delta[1] = 0.0
        body = F[:-1]
        reps = [body + np.concatenate([c * delta, np.zeros(F.shape[1] - 3)]) for c in range(cycles)]
        F = np.concatenate(reps + [F[-1:] + np.concatenate([(cycles - 1) * delta, np.zeros(F.shape[1] - 3)])])
        dt = np.concatenate([np.tile(dt[:-1], cycles), [0.0]])
        if heading_window_s is None:
            # Walking direction = the per-cycle root advance, in our frame.
            d = DEEPMIMIC_TO_GROUND @ delta
            if np.hypot(d[0], d[1]) > 1e-6:
                heading = np.full(F.shape[0], math.atan2(d[1], d[0]))
            else:
                heading_window_s = period
    if heading_window_s is None:
        heading_window_s = DEFAULT_HEADING_WINDOW_S
    times = np.concatenate([[0.0], np.cumsum(dt[:-1])])
    return _analyse(F, times, skeleton, heading=heading, heading_window_s=float(heading_window_s), source=str(path),
                    cycle_period_s=period if loop == 'wrap' else None)


def _interp_frames(walk: MocapWalk, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """DeepMimic frames and headings at times ``t`` (lerp positions / revolute angles, slerp quaternions)."""
    times = walk.times
    i = np.clip(np.searchsorted(times, t, side='right') - 1, 0, walk.n_frames - 2)
    span = times[i + 1] - times[i]
    u = np.where(span > 0, (t - times[i]) / np.where(span > 0, span, 1.0), 0.0)
    u = np.clip(u, 0.0, 1.0)
    A, B = walk.frames[i], walk.frames[i + 1]
    out = A + u[:, None] * (B - A)
    for sl in walk.skeleton.dof_slices().values():
        if sl.stop - sl.start == 4:
            out[:, sl] = _slerp(A[:, sl], B[:, sl], u)
    yaw = walk.poses[i, 3] + u * (walk.poses[i + 1, 3] - walk.poses[i, 3])
    return out, yaw


def resample(walk: MocapWalk, fps: float) -> MocapWalk:
    """The same motion sampled at ``fps`` from its first frame to its last (DeepMimic's interpolation).

    Positions and revolute angles are interpolated linearly, joint quaternions by slerp, and the
    forward kinematics and angles are recomputed; the heading is interpolated linearly.
    """
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0):
        msg = f'fps must be finite and > 0, got {fps}'
        raise ValueError(msg)
    if walk.n_frames < 2:
        msg = 'need at least 2 frames to resample'
        raise ValueError(msg)
    duration = float(walk.times[-1] - walk.times[0])
    n = int(math.floor(duration * fps + 1e-6)) + 1
    t = walk.times[0] + np.arange(n) / fps
    frames, yaw = _interp_frames(walk, t)
    return _analyse(frames, t - t[0], walk.skeleton, heading=yaw, heading_window_s=0.0, source=walk.source,
                    cycle_period_s=walk.cycle_period_s)


# ------------------------------------------------------------------------------------------------------
# Key frames and phase


@dataclass(frozen=True, eq=False)
class MocapKeyFrames:
    """Key instants (double support / heel strike) of a mocap walk and the gait phase they define.

    Attributes
    ----------
    times : (K,) array
        Key instants (s, sub-frame).
    indices : (K,) int array
        Frame nearest each key instant.
    sides : (K,) array of str
        Leading (heel-striking) side: ``'r'`` at phase 0, ``'l'`` at phase 0.5.
    key_phases : (K,) array
        Phase of each key instant (multiples of 0.5; integer for ``'r'``).
    phases : (N,) array
        Unwrapped phase of every frame (linear between key instants, extrapolated with the median
        half period; the first frame's phase is in [0, 1)).
    half_period_s : float
        Median time between consecutive key instants (s).
    stance_side : (N,) array of str
        Pivot foot: the side that struck last (``'r'`` for phase in [0, 0.5) mod 1).
    method : str
    """

    times: np.ndarray
    indices: np.ndarray
    sides: np.ndarray
    key_phases: np.ndarray
    phases: np.ndarray
    half_period_s: float
    stance_side: np.ndarray
    method: str


def _refine(times: np.ndarray, y: np.ndarray, i: int) -> float:
    """Time of the extremum of the parabola through ``y[i-1:i+2]`` (``times[i]`` at the ends)."""
    if i <= 0 or i >= y.size - 1:
        return float(times[i])
    a, b, c = y[i - 1], y[i], y[i + 1]
    den = a - 2 * b + c
    u = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if abs(den) > 1e-12 else 0.0
    return float(times[i] + u * (times[i + 1] - times[i - 1]) / 2)


def _hip_lobes(walk: MocapWalk) -> tuple[np.ndarray, list[np.ndarray]]:
    """``d = r_p_hip - l_p_hip`` and the index runs of constant sign (lobes; a zero sample is skipped)."""
    d = walk.angle('r_p_hip') - walk.angle('l_p_hip')
    sign = np.sign(d)
    cuts = np.nonzero(np.diff(sign) != 0)[0] + 1
    return d, [lobe for lobe in np.split(np.arange(d.size), cuts) if lobe.size and sign[lobe[0]] != 0]


def _hip_keys(walk: MocapWalk, edge_ratio: float) -> list[tuple[float, str]]:
    d, lobes = _hip_lobes(walk)
    cand = []
    for lobe in lobes:
        k = int(lobe[np.argmax(np.abs(d[lobe]))])
        cand.append((k, abs(float(d[k])), k in (0, d.size - 1), 'r' if d[k] > 0 else 'l'))
    interior = [a for _, a, e, _ in cand if not e]
    ref = max(interior) if interior else max((a for _, a, _, _ in cand), default=0.0)
    return [(_refine(walk.times, np.abs(d), k), s) for k, a, e, s in cand if not (e and a < edge_ratio * ref)]


def _feet_keys(walk: MocapWalk, contact_m: float, swing_m: float) -> list[tuple[float, str]]:
    low = walk.foot_heights
    floor = float(np.percentile(low, 10))
    thr = floor + contact_m
    keys = []
    for k, s in enumerate(('l', 'r')):
        h = low[:, k]
        lifted = False
        for i in range(1, h.size):
            if h[i - 1] > floor + swing_m:
                lifted = True
            if lifted and h[i - 1] >= thr > h[i]:
                u = (h[i - 1] - thr) / (h[i - 1] - h[i])
                keys.append((float(walk.times[i - 1] + u * (walk.times[i] - walk.times[i - 1])), s))
                lifted = False
    return keys


def _head_keys(walk: MocapWalk) -> list[tuple[float, str]]:
    z = walk.points['head'][:, 2]
    d, lobes = _hip_lobes(walk)
    keys = []
    for lobe in lobes:  # one valley per step: the lowest head within each lobe of the leg spread
        k = int(lobe[np.argmin(z[lobe])])
        if 0 < k < z.size - 1 and z[k] <= z[k - 1] and z[k] <= z[k + 1]:
            keys.append((_refine(walk.times, z, k), 'r' if d[k] > 0 else 'l'))
    return keys


def estimate_key_frames(walk: MocapWalk, method: str = 'feet', *, contact_m: float = 0.01, swing_m: float = 0.04,
                        edge_ratio: float = 0.9) -> MocapKeyFrames:
    """Ground-truth key instants and gait phase of a mocap walk.

    Parameters
    ----------
    walk : MocapWalk
    method : {'feet', 'hip', 'head'}
        ``'feet'``: initial contacts (heel strikes) -- the lowest corner of the foot box comes down through
        ``floor + contact_m`` after having been higher than ``floor + swing_m`` (floor = 10th percentile of
        :attr:`MocapWalk.foot_heights`); sub-frame by linear interpolation. (The heel alone misses the
        flat-foot landings in the turns of ``humanoid3d_long_walk1.txt``.) ``'hip'``: maximum leg spread -- the extremum
        of ``r_p_hip - l_p_hip`` between its zero crossings (parabolic sub-frame refinement; an extremum at
        the first or last frame counts when it reaches ``edge_ratio`` of the largest interior one).
        ``'head'``: the lowest head (the paper's trajectory valleys) within each lobe of
        ``r_p_hip - l_p_hip`` (a local minimum, not at the first or last frame), side from its sign.
    contact_m, swing_m, edge_ratio : float
        See ``method``.

    Returns
    -------
    MocapKeyFrames

    Raises
    ------
    ValueError
        Unknown method, or fewer than 2 key instants.
    """
    if method == 'feet':
        keys = _feet_keys(walk, contact_m, swing_m)
    elif method == 'hip':
        keys = _hip_keys(walk, edge_ratio)
    elif method == 'head':
        keys = _head_keys(walk)
    else:
        msg = f"method must be 'feet', 'hip' or 'head', got {method!r}"
        raise ValueError(msg)
    keys.sort()
    kept: list[tuple[float, str]] = []
    for tk, s in keys:  # strictly alternating sides: keep the first of a repeated side
        if not kept or kept[-1][1] != s:
            kept.append((tk, s))
    if len(kept) < 2:
        msg = f'found {len(kept)} key instant(s) with method {method!r}; need at least 2'
        raise ValueError(msg)
    kt = np.array([t for t, _ in kept])
    ks = np.array([s for _, s in kept])
    kp = np.arange(len(kept)) * 0.5 + (0.0 if ks[0] == 'r' else 0.5)
    half = float(np.median(np.diff(kt)))
    t = walk.times
    ph = np.interp(t, kt, kp)
    ph = np.where(t < kt[0], kp[0] + (t - kt[0]) / (2 * half), ph)
    ph = np.where(t > kt[-1], kp[-1] + (t - kt[-1]) / (2 * half), ph)
    shift = -math.floor(ph[0] + 1e-9)
    ph, kp = ph + shift, kp + shift
    idx = np.clip(np.searchsorted(t, kt), 0, t.size - 1)
    prev = np.clip(idx - 1, 0, t.size - 1)
    idx = np.where(np.abs(t[prev] - kt) <= np.abs(t[idx] - kt), prev, idx)
    seg = np.floor(ph * 2.0 + 1e-9).astype(int)
    stance = np.where(seg % 2 == 0, 'r', 'l')
    return MocapKeyFrames(times=kt, indices=idx.astype(int), sides=ks, key_phases=kp, phases=ph,
                          half_period_s=half, stance_side=stance, method=method)


# ------------------------------------------------------------------------------------------------------
# Rendering as a synthetic walk


def mocap_to_synthetic(walk: MocapWalk, *, body: BodyShape | None = None, direction: int = 1, depth_y_m: float = 4.0,
                       fps: float | None = None, key_method: str = 'feet', yaw: str = 'constant',
                       ground_contact: str = 'lowest', start_x_m: float | None = None,
                       motion: MotionModel | None = None) -> SyntheticWalk:
    """Our body model driven by the mocap limb angles, with planted stance feet: a render-ready walk.

    The limb angles are the mocap's (no scaling); the torso position follows from the stance foot
    (:func:`gait_fitter.kinematics.place_on_foot`, as :func:`gait_sim.synthesis.synthesize_walk`): the
    pivot is the side that struck last (from :func:`estimate_key_frames`), and at each key instant the
    leading foot becomes the pivot where its sole is at that instant, so a planted foot never slides in
    x/y. ``ground_contact='lowest'`` puts the lower sole on the floor, ``'stance'`` the stance sole.

    Parameters
    ----------
    walk : MocapWalk
    body : BodyShape, optional
        Default ``BodyShape.from_height(1.75)``.
    direction : {1, -1}
        +1 walks toward +x (yaw 0), -1 toward -x (yaw pi).
    depth_y_m : float
        Mean ground y of the torso (distance from the camera plane) (m).
    fps : float, optional
        Resample the mocap to this rate first (default: keep its rate).
    key_method : str
        Passed to :func:`estimate_key_frames`.
    yaw : {'constant', 'mocap'}
        ``'constant'``: heading exactly 0 / pi (the lateral walker of the fitter). ``'mocap'``: the
        mocap heading relative to its circular mean, added to 0 / pi (turns are reproduced).
    ground_contact : {'lowest', 'stance'}
    start_x_m : float, optional
        Torso x at the first frame; default centres the walk on x = 0.
    motion : MotionModel, optional
        Stored in the result (default :meth:`MotionModel.default`); ``scales['kappa']`` is the mean
        leading hip angle at the key frames over ``motion.hip_max_rad``, the other scales are NaN.

    Returns
    -------
    SyntheticWalk
        ``render_frames(result, camera)`` renders it; ``result.poses`` is the ground truth.
    """
    if direction not in (1, -1):
        msg = f'direction must be +1 or -1, got {direction}'
        raise ValueError(msg)
    if yaw not in ('constant', 'mocap'):
        msg = f"yaw must be 'constant' or 'mocap', got {yaw!r}"
        raise ValueError(msg)
    if ground_contact not in ('lowest', 'stance'):
        msg = f"ground_contact must be 'lowest' or 'stance', got {ground_contact!r}"
        raise ValueError(msg)
    if fps is not None and not math.isclose(float(fps), walk.fps, rel_tol=1e-6):
        walk = resample(walk, fps)
    body = body or BodyShape.from_height(1.75)
    motion = motion or MotionModel.default()
    keys = estimate_key_frames(walk, key_method)
    n = walk.n_frames
    angles = walk.angles.copy()
    base = 0.0 if direction == 1 else math.pi
    if yaw == 'constant':
        yaws = np.full(n, base)
    else:
        m = walk.poses[:, 3]
        ref = math.atan2(float(np.mean(np.sin(m))), float(np.mean(np.cos(m))))
        yaws = base + float(_wrap(m[0] - ref)) + (m - m[0])
    times = walk.times - walk.times[0]
    phases = keys.phases
    seg = np.floor(phases * 2.0 + 1e-9).astype(int)
    stance = keys.stance_side

    def at(t: float) -> tuple[np.ndarray, float]:
        a = np.array([np.interp(t, walk.times, angles[:, j]) for j in range(8)])
        return a, float(np.interp(t, walk.times, yaws))

    side_of = {True: 'r', False: 'l'}
    j0, j1 = int(seg[0]), int(seg[-1])
    prints_xy: dict[int, np.ndarray] = {}
    first = side_of[j0 % 2 == 0]
    y0 = yaws[0]
    left0 = np.array([-math.sin(y0), math.cos(y0)])
    prints_xy[j0] = (body.hip_width_m / 2) * left0 * (1 if first == 'l' else -1)
    key_time = {int(round(2 * p)): t for p, t in zip(keys.key_phases, keys.times, strict=True)}
    half = keys.half_period_s
    for j in range(j0 + 1, j1 + 1):
        old, new = side_of[(j - 1) % 2 == 0], side_of[j % 2 == 0]
        tk = key_time.get(j)
        if tk is None:  # extrapolated key (outside the detected ones): from the phase line
            tk = float(np.interp(j / 2.0, phases, walk.times)) if phases[0] <= j / 2 <= phases[-1] else \
                float(walk.times[0] + (j / 2.0 - phases[0]) * 2 * half)
        a_k, yaw_k = at(tk)
        root = place_on_foot(a_k, body, stance_side=old, foot_xy=prints_xy[j - 1], yaw=yaw_k)
        off = sole_offsets(a_k, body)[0 if new == 'l' else 1]
        c, s = math.cos(yaw_k), math.sin(yaw_k)
        prints_xy[j] = root[:2] + np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
    foot_xy = np.array([prints_xy[int(j)] for j in seg])
    xyz = place_on_foot(angles, body, stance_side=stance, foot_xy=foot_xy, yaw=yaws)
    if ground_contact == 'lowest':
        xyz[:, 2] = -sole_offsets(angles, body)[:, :, 2].min(axis=1)
    shift = np.zeros(2)
    shift[1] = float(depth_y_m) - float(np.mean(xyz[:, 1]))
    shift[0] = -0.5 * (xyz[0, 0] + xyz[-1, 0]) if start_x_m is None else float(start_x_m) - xyz[0, 0]
    xyz[:, :2] += shift
    poses = np.column_stack([xyz, yaws, angles])
    footprints = []
    for j in range(j0, j1 + 1):
        fr = np.nonzero(seg == j)[0]
        footprints.append(Footprint(side=side_of[j % 2 == 0], xy=prints_xy[j] + shift,
                                    first_frame=int(fr[0]) if fr.size else -1,
                                    last_frame=int(fr[-1]) if fr.size else -1,
                                    start_phase=j / 2.0, end_phase=(j + 1) / 2.0))
    lead = np.array([angles[i, 1] if s == 'r' else angles[i, 0] for i, s in zip(keys.indices, keys.sides, strict=True)])
    kappa = float(np.mean(lead) / motion.hip_max_rad) if lead.size else math.nan
    return SyntheticWalk(poses=poses, phases=phases, times=times, fps=walk.fps, half_period_s=keys.half_period_s,
                         key_frame_indices=keys.indices, key_frame_phases=keys.key_phases,
                         key_frame_sides=keys.sides, stance_side=stance, footprints=tuple(footprints), body=body,
                         motion=motion, scales={'kappa': kappa, 'knee_scale': math.nan,
                                                'shoulder_scale': math.nan, 'elbow_scale': math.nan},
                         direction=direction)
