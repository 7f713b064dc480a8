"""Hierarchical forward kinematics of the 12-DOF walking model (homogeneous 4x4 transforms, Euler angles).

The paper's full structure (Sappa et al. 2005, sec. 3.1) has 16 links and 22 DOF: 6 for the torso root
(3 position, 3 orientation) and 4 for each arm and leg, with a rigid head-torso. For walking it is
reduced to 12 DOF: limbs move in planes parallel to the walking direction (sagittal planes) with 2 DOF
each, and the torso stays upright with only its heading free, so 4 for the torso (x, y, z, yaw).

Pose vector, in :data:`gait_common.names.JOINT_NAMES` order::

    torso_x torso_y torso_z torso_yaw l_p_hip r_p_hip l_knee r_knee l_p_shoulder r_p_shoulder l_elbow r_elbow

Frames (all right-handed):

- ground ``gait_ground``: z up, floor z = 0 (see ``docs/design.md``).
- torso (root): origin at the midpoint of the hip joints, ``T = Trans(torso_x, torso_y, torso_z) Rz(yaw)``;
  x forward (walking direction), y to the walker's left, z up.
- limb segments: origin at the proximal joint, hanging along -z at angle 0. A sagittal rotation by
  ``a`` is ``S(a) = Ry(-a)``: it turns the downward axis ``(0, 0, -1)`` to ``(sin a, 0, -cos a)``, i.e.
  toward +x (forward) for ``a > 0``.

Chain::

    thigh    = torso    Trans(0, +-hip_width/2, 0)                       S(p_hip)
    shank    = thigh    Trans(0, 0, -thigh)                              S(-knee)     # flexion turns it back
    foot     = shank    Trans(0, 0, -shank)                              S(knee - p_hip)  # kept level
    upper_arm= torso    Trans(shoulder_line, +-shoulder_width/2)          S(p_shoulder)  # torso_length up, leaned
    forearm  = upper_arm Trans(0, 0, -upper_arm)                         S(elbow)     # flexion turns it forward

So the shank points at ``p_hip - knee`` from the downward vertical and the forearm at
``p_shoulder + elbow``. The model has no ankle DOF; the foot is held level (an implicit ankle) so the
whole sole of the stance foot lies on the floor. The sole point is straight below the ankle by
``ankle_height_m``; heel and toe are ``heel_m`` behind and ``foot_length_m - heel_m`` ahead of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gait_common.names import JOINT_INDEX, JOINT_NAMES
from gait_fitter.body import BodyShape

#: Order of the 8 limb angles (the last 8 of JOINT_NAMES; the order of MotionModel.angles).
ANGLE_NAMES = JOINT_NAMES[4:]
#: Named points of a :class:`Skeleton` (``l_``/``r_`` prefixed ones exist per side).
SIDE_POINTS = ('hip', 'knee', 'ankle', 'sole', 'heel', 'toe', 'shoulder', 'elbow', 'wrist', 'fingertip')
CENTRE_POINTS = ('root', 'neck', 'head_top')

FloatArray = NDArray[np.float64]


def _as_pose(pose: ArrayLike) -> tuple[FloatArray, bool]:
    p = np.asarray(pose, dtype=np.float64)
    single = p.ndim == 1
    if p.shape[-1:] != (12,) or p.ndim not in (1, 2):
        msg = f'pose must have shape (12,) or (N, 12), got {p.shape}'
        raise ValueError(msg)
    return np.atleast_2d(p), single


def trans(x: ArrayLike, y: ArrayLike, z: ArrayLike) -> FloatArray:
    """Translations ``(N, 4, 4)`` from broadcastable coordinate arrays."""
    bx, by, bz = np.broadcast_arrays(np.atleast_1d(x), np.atleast_1d(y), np.atleast_1d(z))
    T = np.zeros(bx.shape + (4, 4))
    T[..., 0, 0] = T[..., 1, 1] = T[..., 2, 2] = T[..., 3, 3] = 1.0
    T[..., 0, 3], T[..., 1, 3], T[..., 2, 3] = bx, by, bz
    return T


def rot_z(a: ArrayLike) -> FloatArray:
    """Rotations about z by ``a`` (rad), ``(N, 4, 4)``."""
    r = np.atleast_1d(np.asarray(a, dtype=np.float64))
    c, s = np.cos(r), np.sin(r)
    T = np.zeros(r.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 1, 0], T[..., 1, 1] = c, -s, s, c
    T[..., 2, 2] = T[..., 3, 3] = 1.0
    return T


def rot_sagittal(a: ArrayLike) -> FloatArray:
    """Sagittal rotations ``S(a) = Ry(-a)`` (rad), ``(N, 4, 4)``: positive swings a hanging limb forward."""
    r = np.atleast_1d(np.asarray(a, dtype=np.float64))
    c, s = np.cos(r), np.sin(r)
    T = np.zeros(r.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 2], T[..., 2, 0], T[..., 2, 2] = c, -s, s, c
    T[..., 1, 1] = T[..., 3, 3] = 1.0
    return T


@dataclass(frozen=True)
class Skeleton:
    """Result of :func:`forward_kinematics`.

    For a single pose every transform is ``(4, 4)`` and every point ``(3,)``; for ``N`` poses they
    are ``(N, 4, 4)`` and ``(N, 3)``.

    Attributes
    ----------
    part_transforms : dict of str to array
        Part frame -> ground frame for each of the 16 parts (keys :data:`gait_fitter.body.PART_NAMES`).
    segment_transforms : dict of str to array
        Segment frame -> ground frame (keys :data:`gait_fitter.body.SEGMENT_NAMES`).
    points : dict of str to array
        Ground-frame points (m): ``root``, ``neck`` (shoulder-line midpoint), ``head_top`` and, per
        side (``l_``/``r_``), ``hip knee ankle sole heel toe shoulder elbow wrist fingertip``.
    """

    part_transforms: dict[str, FloatArray]
    segment_transforms: dict[str, FloatArray]
    points: dict[str, FloatArray]

    def __getitem__(self, name: str) -> FloatArray:
        """The point called ``name``."""
        return self.points[name]


def shoulder_line(body: BodyShape) -> tuple[float, float]:
    """Forward (x) and up (z) position of the shoulder joints in the torso frame (m): ``torso_length_m`` above
    the hip line, leaned forward by ``trunk_lean_rad``."""
    a = body.trunk_lean_rad
    return body.torso_length_m * math.sin(a), body.torso_length_m * math.cos(a)


def _segment_transforms(P: FloatArray, body: BodyShape) -> dict[str, FloatArray]:
    J = JOINT_INDEX
    torso = trans(P[:, 0], P[:, 1], P[:, 2]) @ rot_z(P[:, 3])
    segs = {'torso': torso}
    for side, sgn in (('l', 1.0), ('r', -1.0)):
        hip = P[:, J[f'{side}_p_hip']]
        knee = P[:, J[f'{side}_knee']]
        thigh = torso @ trans(0.0, sgn * body.hip_width_m / 2, 0.0) @ rot_sagittal(hip)
        shank = thigh @ trans(0.0, 0.0, -body.thigh_m) @ rot_sagittal(-knee)
        foot = shank @ trans(0.0, 0.0, -body.shank_m) @ rot_sagittal(knee - hip)
        sh = P[:, J[f'{side}_p_shoulder']]
        el = P[:, J[f'{side}_elbow']]
        sx, sz = shoulder_line(body)
        upper = torso @ trans(sx, sgn * body.shoulder_width_m / 2, sz) @ rot_sagittal(sh)
        fore = upper @ trans(0.0, 0.0, -body.upper_arm_m) @ rot_sagittal(el)
        segs.update({f'{side}_thigh': thigh, f'{side}_shank': shank, f'{side}_foot': foot,
                     f'{side}_upper_arm': upper, f'{side}_forearm': fore})
    return segs


#: Segment order of the compiled chain (``gait_fitter.raster.segments``).
SEGMENT_ORDER = ('torso', 'l_thigh', 'l_shank', 'l_foot', 'l_upper_arm', 'l_forearm',
                 'r_thigh', 'r_shank', 'r_foot', 'r_upper_arm', 'r_forearm')


def _apply(T: FloatArray, p: tuple[float, float, float]) -> FloatArray:
    return T[..., :3, :3] @ np.asarray(p, dtype=np.float64) + T[..., :3, 3]


def forward_kinematics(pose: ArrayLike, body: BodyShape) -> Skeleton:
    """Place every body part and joint of the 12-DOF model in the ground frame.

    Parameters
    ----------
    pose : (12,) or (N, 12) array
        Pose vector(s) in :data:`gait_common.names.JOINT_NAMES` order (m, rad).
    body : BodyShape
        Segment lengths and parts.

    Returns
    -------
    Skeleton
        Transforms ``(4, 4)`` / points ``(3,)`` for one pose, ``(N, 4, 4)`` / ``(N, 3)`` for N poses.
    """
    P, single = _as_pose(pose)
    segs = _segment_transforms(P, body)
    parts = {p.name: segs[p.segment] @ p.mount() for p in body.parts}
    pts: dict[str, FloatArray] = {}
    torso = segs['torso']
    pts['root'] = torso[:, :3, 3].copy()
    c, s = math.cos(body.trunk_lean_rad), math.sin(body.trunk_lean_rad)
    top = body.torso_length_m + body.neck_m + body.head_m
    pts['neck'] = _apply(torso, (body.torso_length_m * s, 0.0, body.torso_length_m * c))
    pts['head_top'] = _apply(torso, (top * s, 0.0, top * c))
    toe = body.foot_length_m - body.heel_m
    for side in ('l', 'r'):
        th, sk, ft = segs[f'{side}_thigh'], segs[f'{side}_shank'], segs[f'{side}_foot']
        ua, fa = segs[f'{side}_upper_arm'], segs[f'{side}_forearm']
        pts[f'{side}_hip'] = th[:, :3, 3].copy()
        pts[f'{side}_knee'] = sk[:, :3, 3].copy()
        pts[f'{side}_ankle'] = ft[:, :3, 3].copy()
        pts[f'{side}_sole'] = _apply(ft, (0.0, 0.0, -body.ankle_height_m))
        pts[f'{side}_heel'] = _apply(ft, (-body.heel_m, 0.0, -body.ankle_height_m))
        pts[f'{side}_toe'] = _apply(ft, (toe, 0.0, -body.ankle_height_m))
        pts[f'{side}_shoulder'] = ua[:, :3, 3].copy()
        pts[f'{side}_elbow'] = fa[:, :3, 3].copy()
        pts[f'{side}_wrist'] = _apply(fa, (0.0, 0.0, -body.forearm_m))
        pts[f'{side}_fingertip'] = _apply(fa, (0.0, 0.0, -body.forearm_m - body.hand_m))
    if single:
        parts = {k: v[0] for k, v in parts.items()}
        segs = {k: v[0] for k, v in segs.items()}
        pts = {k: v[0] for k, v in pts.items()}
    return Skeleton(parts, segs, pts)


def _as_angles(angles: ArrayLike) -> tuple[FloatArray, bool]:
    a = np.asarray(angles, dtype=np.float64)
    if a.shape[-1:] != (8,) or a.ndim not in (1, 2):
        msg = f'angles must have shape (8,) or (N, 8) ({", ".join(ANGLE_NAMES)}), got {a.shape}'
        raise ValueError(msg)
    return np.atleast_2d(a), a.ndim == 1


def sole_offsets(angles: ArrayLike, body: BodyShape) -> FloatArray:
    """Sole points relative to the torso root, in the torso frame (x forward, y left, z up).

    Parameters
    ----------
    angles : (8,) or (N, 8) array
        Limb angles in :data:`ANGLE_NAMES` order (rad).
    body : BodyShape

    Returns
    -------
    offsets : (2, 3) or (N, 2, 3) array
        Row 0 the left sole, row 1 the right sole (m).
    """
    if isinstance(angles, np.ndarray) and angles.shape == (8,):  # one pose: the same arithmetic on scalars
        th, sh, hw, ah = body.thigh_m, body.shank_m, body.hip_width_m, body.ankle_height_m
        rows = []
        for sgn, ih, ik in ((1.0, 0, 2), (-1.0, 1, 3)):
            hip, knee = float(angles[ih]), float(angles[ik])
            rows.append((th * math.sin(hip) + sh * math.sin(hip - knee), sgn * hw / 2,
                         -th * math.cos(hip) - sh * math.cos(hip - knee) - ah))
        return np.array(rows)
    A, single = _as_angles(angles)
    out = np.empty((A.shape[0], 2, 3))
    for i, (sgn, ih, ik) in enumerate(((1.0, 0, 2), (-1.0, 1, 3))):
        h, k = A[:, ih], A[:, ik]
        out[:, i, 0] = body.thigh_m * np.sin(h) + body.shank_m * np.sin(h - k)
        out[:, i, 1] = sgn * body.hip_width_m / 2
        out[:, i, 2] = -body.thigh_m * np.cos(h) - body.shank_m * np.cos(h - k) - body.ankle_height_m
    return out[0] if single else out


def place_on_foot(angles: ArrayLike, body: BodyShape, *, stance_side: str | ArrayLike,
                  foot_xy: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """Torso-root position that puts the stance foot's sole on the floor at ``foot_xy``.

    The paper's pivot-foot construction (Fig. 7): the stance (pivot) foot A stays fixed while the limb
    angles change, and the hip H (the torso root) follows from A and the leg angles.

    Parameters
    ----------
    angles : (8,) or (N, 8) array
        Limb angles in :data:`ANGLE_NAMES` order (rad).
    body : BodyShape
    stance_side : {'l', 'r'} or (N,) array of them
        Which foot is planted.
    foot_xy : (2,) or (N, 2) array
        Ground position of the planted sole point (m).
    yaw : float or (N,) array
        Heading (rad).

    Returns
    -------
    torso_xyz : (3,) or (N, 3) array
        ``torso_x, torso_y, torso_z`` (m); the sole of the stance foot is then at ``(foot_xy, 0)``.
    """
    A, single = _as_angles(angles)
    n = A.shape[0]
    side = np.broadcast_to(np.asarray(stance_side), (n,))
    if not np.all(np.isin(side, ('l', 'r'))):
        msg = f"stance_side must be 'l' or 'r', got {np.unique(side).tolist()}"
        raise ValueError(msg)
    xy = np.asarray(foot_xy, dtype=float)
    if xy.shape[-1:] != (2,):
        msg = f'foot_xy must have shape (2,) or (N, 2), got {xy.shape}'
        raise ValueError(msg)
    xy = np.broadcast_to(xy, (n, 2))
    yaw = np.broadcast_to(np.asarray(yaw, dtype=float), (n,))
    off = sole_offsets(A, body)
    o = np.where((side == 'l')[:, None], off[:, 0], off[:, 1])
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty((n, 3))
    out[:, 0] = xy[:, 0] - (c * o[:, 0] - s * o[:, 1])
    out[:, 1] = xy[:, 1] - (s * o[:, 0] + c * o[:, 1])
    out[:, 2] = -o[:, 2]
    return out[0] if single else out


def step_length(angles: ArrayLike, body: BodyShape) -> FloatArray:
    """Signed distance (m) of the left sole ahead of the right sole along the heading.

    Parameters
    ----------
    angles : (8,) or (N, 8) array
        Limb angles in :data:`ANGLE_NAMES` order (rad).

    Returns
    -------
    float or (N,) array
        ``x_left - x_right`` in the torso frame; positive when the left foot leads.
    """
    off = sole_offsets(angles, body)
    return off[..., 0, 0] - off[..., 1, 0]


def closed_chain_hip_angle(step_length_m: float, leg_length_m: float, *, knee_flex_rad: float = 0.0,
                           thigh_m: float | None = None) -> tuple[float, float]:
    """Hip angles at double support from the distance between the two footprints (stick geometry).

    The two legs and the floor close a kinematic chain (the paper's Fig. 7, posture 1/3): hip H above
    the floor and two sole points A (trailing) and B (leading) a step ``s`` apart. With both legs
    alike, H is above the midpoint of AB and the triangle ABH is isosceles with sides ``L`` (hip to
    sole). For straight legs ``L = leg_length_m`` and the hip angles are ``+-asin(s / (2 L))``.

    With both knees flexed by ``k`` (the distal part of length ``S = leg_length_m - thigh_m`` taken as
    one stick from the knee to the sole), the hip-sole distance is
    ``L = sqrt(T^2 + S^2 + 2 T S cos k)`` (law of cosines) and the thigh sits ahead of the hip-sole
    line by ``d = atan2(S sin k, T + S cos k)``, so the angles are ``+asin(s / 2L) + d`` (leading)
    and ``-asin(s / 2L) + d`` (trailing).

    With this package's body the feet are held level, so both ankles sit ``ankle_height_m`` above their
    soles and the chain closes through the ankles: pass ``leg_length_m = body.hip_ankle_m`` (thigh +
    shank) and ``thigh_m = body.thigh_m`` and the result is exact for :func:`forward_kinematics`
    (both soles on the floor, ``step_length_m`` apart). For the key-frame pose of the motion curves
    (unequal knee angles) use :meth:`gait_fitter.motion.MotionModel.kappa_for_step`.

    Parameters
    ----------
    step_length_m : float
        Distance between the two footprints along the walking direction (m), >= 0.
    leg_length_m : float
        Hip joint to sole with the leg straight (m), > 0.
    knee_flex_rad : float
        Knee flexion of both legs (rad).
    thigh_m : float, optional
        Thigh length (m); required when ``knee_flex_rad != 0``.

    Returns
    -------
    (leading_rad, trailing_rad) : tuple of float
        Hip angles from the downward vertical (+ = knee ahead).

    Raises
    ------
    ValueError
        If the step is negative or longer than the two legs can span (``s > 2 L``).
    """
    s, L = float(step_length_m), float(leg_length_m)
    if not (math.isfinite(L) and L > 0):
        msg = f'leg_length_m must be finite and > 0, got {L}'
        raise ValueError(msg)
    if not (math.isfinite(s) and s >= 0):
        msg = f'step_length_m must be finite and >= 0, got {s}'
        raise ValueError(msg)
    k = float(knee_flex_rad)
    delta = 0.0
    if k != 0.0:
        if thigh_m is None or not (0 < thigh_m < L):
            msg = f'thigh_m must be in (0, leg_length_m={L}) when knee_flex_rad != 0, got {thigh_m}'
            raise ValueError(msg)
        T, S = float(thigh_m), L - float(thigh_m)
        L = math.sqrt(T * T + S * S + 2 * T * S * math.cos(k))
        delta = math.atan2(S * math.sin(k), T + S * math.cos(k))
    if s > 2 * L:
        msg = (f'step_length_m={s:.3f} m exceeds what two legs of {L:.3f} m (hip to sole) can span '
               f'({2 * L:.3f} m)')
        raise ValueError(msg)
    b = math.asin(s / (2 * L))
    return b + delta, -b + delta
