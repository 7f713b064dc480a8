"""Human body of 16 tapered superquadrics with segment lengths from anthropometric height ratios.

Superquadric (Sappa et al. 2005, eq. 1), for -pi/2 <= theta <= pi/2 and -pi <= phi <= pi::

    x1 = a1 * C(theta, e1) * C(phi, e2)
    x2 = a2 * C(theta, e1) * S(phi, e2)
    x3 = a3 * S(theta, e1)

with the signed powers ``C(w, e) = sign(cos w) |cos w|^e`` and ``S(w, e) = sign(sin w) |sin w|^e``.
``e2`` is the squareness in the x1-x2 plane (the plane holding the long axis), ``e1`` the squareness of
the cross-sections perpendicular to the long axis (the x1-x3 plane).

Tapering along the part's own y axis (eq. 2; the form used here)::

    X = (t1 * x2 / a2 + 1) * x1
    Y = x2
    Z = (t3 * x2 / a2 + 1) * x3,        -1 <= t1, t3 <= 1

so the end at ``Y = +a2`` is ``(1 + t)`` times as wide as the middle and the end at ``Y = -a2`` is
``(1 - t)`` times as wide.

Part frame: origin at the superquadric centre; +y along the long axis, pointing to the proximal joint
(up for a standing body; for the feet, forward toward the toes); +x the sagittal depth direction
(forward; up for the feet); +z completes a right-handed frame (the walker's right for the limbs and
torso; the walker's left for the feet). Hence ``a1`` = half depth, ``a2`` = half length,
``a3`` = half lateral width, and a positive taper makes the proximal end (the toe end for the feet)
wider.

The 16 parts (label id = index + 1 in :data:`PART_NAMES`): head, neck, thorax (upper torso), pelvis
(lower torso / abdomen), left/right upper arm, forearm, hand, thigh, shank, foot. Head, neck, thorax
and pelvis are rigid with the torso root (the paper's rigid head-torso approximation); hands are rigid
with the forearms (no wrist DOF); the feet are kept level with the floor (an implicit ankle; see
:mod:`gait_fitter.kinematics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from gait_common.validate import choice, limits, ranged, validate

#: The 16 body parts; the label id of a part in :meth:`SilhouetteRenderer.render_labels` is index + 1.
PART_NAMES = (
    'head', 'neck', 'thorax', 'pelvis',
    'l_upper_arm', 'r_upper_arm', 'l_forearm', 'r_forearm', 'l_hand', 'r_hand',
    'l_thigh', 'r_thigh', 'l_shank', 'r_shank', 'l_foot', 'r_foot',
)
#: Label id (1..16) of each part.
PART_ID = {name: i + 1 for i, name in enumerate(PART_NAMES)}

#: Rigid segments of the kinematic tree (see :mod:`gait_fitter.kinematics`).
SEGMENT_NAMES = (
    'torso', 'l_thigh', 'r_thigh', 'l_shank', 'r_shank', 'l_foot', 'r_foot',
    'l_upper_arm', 'r_upper_arm', 'l_forearm', 'r_forearm',
)


def _spow(x: np.ndarray, e: float) -> np.ndarray:
    out: np.ndarray = np.sign(x) * np.abs(x) ** e
    return out


@lru_cache(maxsize=256)
def _grid_powers(e1: float, e2: float, n_theta: int, n_phi: int) -> tuple[np.ndarray, ...]:
    """``C(theta, e1), S(theta, e1), C(phi, e2), S(phi, e2)`` on the sampling grid of
    :meth:`Superquadric.surface_points` (read-only; shared by every part of that squareness: a renderer for a
    new build samples its parts without recomputing them)."""
    theta = np.linspace(-math.pi / 2, math.pi / 2, n_theta)
    phi = np.linspace(-math.pi, math.pi, n_phi, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing='ij')
    out = (_spow(np.cos(th), e1), _spow(np.sin(th), e1), _spow(np.cos(ph), e2), _spow(np.sin(ph), e2))
    for a in out:
        a.setflags(write=False)
    return out


def _beta(a: float, b: float) -> float:
    return math.exp(math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b))


@dataclass(frozen=True)
class Superquadric:
    """A superquadric tapered along its own y axis (see the module docstring for the exact form).

    Parameters
    ----------
    a1, a2, a3 : float
        Half sizes along the part's x (depth), y (long axis) and z (lateral) axes (m), > 0.
    e1, e2 : float
        Squareness: ``e1`` of the cross-sections perpendicular to y, ``e2`` in the x-y plane.
        In (0, 2]; values <= 1 keep the shape convex (0.1 ~ box, 1 = ellipsoid).
    t1, t3 : float
        Linear tapering of the x and z extents along y, in [-1, 1].
    """

    a1: float = field(metadata=limits(0.0, lo_open=True))
    a2: float = field(metadata=limits(0.0, lo_open=True))
    a3: float = field(metadata=limits(0.0, lo_open=True))
    e1: float = ranged(1.0, 0.0, 2.0, lo_open=True)
    e2: float = ranged(1.0, 0.0, 2.0, lo_open=True)
    t1: float = ranged(0.0, -1.0, 1.0)
    t3: float = ranged(0.0, -1.0, 1.0)

    def __post_init__(self) -> None:
        validate(self)

    def surface_points(self, n_theta: int = 9, n_phi: int = 16) -> np.ndarray:
        """Points on the surface, in the part frame.

        Parameters
        ----------
        n_theta : int
            Samples of the latitude ``theta`` over [-pi/2, pi/2], poles included (>= 2).
        n_phi : int
            Samples of the longitude ``phi`` over [-pi, pi) (>= 3).

        Returns
        -------
        points : (n_theta * n_phi, 3) float array
            Surface points (m), part frame.
        """
        if n_theta < 2 or n_phi < 3:
            msg = f'need n_theta >= 2 and n_phi >= 3, got n_theta={n_theta}, n_phi={n_phi}'
            raise ValueError(msg)
        ct, st, cp, sp = _grid_powers(self.e1, self.e2, n_theta, n_phi)
        return self._surface(ct, st, cp, sp).reshape(-1, 3)

    def surface_at(self, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Surface points ``(..., 3)`` (part frame, m) at broadcastable parameter arrays (rad)."""
        th, ph = np.broadcast_arrays(np.asarray(theta, dtype=float), np.asarray(phi, dtype=float))
        return self._surface(_spow(np.cos(th), self.e1), _spow(np.sin(th), self.e1),
                             _spow(np.cos(ph), self.e2), _spow(np.sin(ph), self.e2))

    def _surface(self, ct: np.ndarray, st: np.ndarray, cp: np.ndarray, sp: np.ndarray) -> np.ndarray:
        x1 = self.a1 * ct * cp
        x2 = self.a2 * ct * sp
        x3 = self.a3 * st
        return np.stack(self.taper(x1, x2, x3), axis=-1)

    def taper(self, x1: np.ndarray, x2: np.ndarray, x3: np.ndarray) -> tuple[np.ndarray, ...]:
        """Apply eq. 2 to untapered coordinates; returns ``(X, Y, Z)``."""
        return ((self.t1 * x2 / self.a2 + 1.0) * x1, x2, (self.t3 * x2 / self.a2 + 1.0) * x3)

    def inside_outside(self, points: np.ndarray) -> np.ndarray:
        """The inside-outside function ``F`` at part-frame points ``(..., 3)``: < 1 inside, 1 on, > 1 out."""
        p = np.asarray(points, dtype=float)
        if p.shape[-1] != 3:
            msg = f'points must have shape (..., 3), got {p.shape}'
            raise ValueError(msg)
        y = p[..., 1]
        with np.errstate(divide='ignore', invalid='ignore'):
            x1 = p[..., 0] / (self.t1 * y / self.a2 + 1.0)
            x3 = p[..., 2] / (self.t3 * y / self.a2 + 1.0)
        f12 = np.abs(x1 / self.a1) ** (2 / self.e2) + np.abs(y / self.a2) ** (2 / self.e2)
        f = f12 ** (self.e2 / self.e1) + np.abs(x3 / self.a3) ** (2 / self.e1)
        return np.where(np.isfinite(f), f, np.inf)

    def volume(self) -> float:
        """Enclosed volume (m^3), analytic.

        Untapered: ``V0 = 2 a1 a2 a3 e1 e2 B(e1/2 + 1, e1) B(e2/2, e2/2)`` (Jaklic et al. 2000). Tapering
        scales each slice at height y by ``(1 + t1 y/a2)(1 + t3 y/a2)``; the odd terms vanish, leaving
        ``V = V0 + t1 t3 / a2^2 * Iyy`` with ``Iyy = int y^2 dV = a1 a2^3 a3 e1 e2 / 2 * B(3e2/2, e2/2) *
        B(e1/2, 2e1 + 1)``.
        """
        a1, a2, a3, e1, e2 = self.a1, self.a2, self.a3, self.e1, self.e2
        v0 = 2 * a1 * a2 * a3 * e1 * e2 * _beta(e1 / 2 + 1, e1) * _beta(e2 / 2, e2 / 2)
        iyy = 0.5 * a1 * a2 ** 3 * a3 * e1 * e2 * _beta(1.5 * e2, e2 / 2) * _beta(e1 / 2, 2 * e1 + 1)
        return v0 + self.t1 * self.t3 / a2 ** 2 * iyy

    def section_area(self) -> float:
        """Area of the untapered mid-section z = 0 (the x-y superellipse), ``a1 a2 e2 B(e2/2, e2/2)`` (m^2).

        This is the area seen along the part's z axis under orthographic projection when untapered.
        """
        return self.a1 * self.a2 * self.e2 * _beta(self.e2 / 2, self.e2 / 2)

    def scaled_width(self, factor: float) -> Superquadric:
        """The same part with its depth and lateral half sizes (``a1``, ``a3``) scaled by ``factor``."""
        return replace(self, a1=self.a1 * factor, a3=self.a3 * factor)


@dataclass(frozen=True)
class Part:
    """One body part: a superquadric mounted on a kinematic segment.

    ``centre`` is the superquadric centre in the segment frame (m). Segment frames have x forward,
    y to the walker's left, z up when all joint angles are 0; limbs hang along -z from their proximal
    joint at the segment origin. ``axis`` says how the part frame sits in the segment frame: ``'up'``
    (part y = segment +z, part x = segment +x, part z = segment -y) or ``'forward'`` (feet: part y =
    segment +x, part x = segment +z, part z = segment +y).
    """

    name: str
    segment: str
    shape: Superquadric
    centre: tuple[float, float, float]
    axis: str = choice('up', ('up', 'forward'))
    #: Forward pitch of the part about the segment origin (rad): the trunk lean of the upper body.
    lean: float = ranged(0.0, -math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        validate(self)

    def mount(self) -> np.ndarray:
        """Part frame -> segment frame, ``(4, 4)``."""
        T = np.eye(4)
        if self.axis == 'up':
            T[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
        else:
            T[:3, :3] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
        T[:3, 3] = self.centre
        if self.lean:
            c, s = math.cos(self.lean), math.sin(self.lean)
            R = np.eye(4)
            R[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
            T = R @ T
        return T


# Segment lengths as fractions of standing height H, from Winter, "Biomechanics and Motor Control of
# Human Movement" (4th ed., Fig. 4.1, after Drillis & Contini 1966): vertex-chin 0.130, chin height
# 0.870, shoulder (acromion) height 0.818, hip (greater trochanter) height 0.530, knee 0.285, ankle
# 0.039; upper arm 0.186, forearm 0.146, hand 0.108; shoulder width 0.259, hip width 0.191; foot
# length 0.152, foot width 0.055.
_WINTER = {
    'head': 0.130, 'neck': 0.870 - 0.818, 'torso': 0.818 - 0.530,
    'thigh': 0.530 - 0.285, 'shank': 0.285 - 0.039, 'ankle': 0.039,
    'upper_arm': 0.186, 'forearm': 0.146, 'hand': 0.108,
    'shoulder_width': 0.259, 'hip_width': 0.191, 'foot_length': 0.152, 'foot_width': 0.055,
}


@dataclass(frozen=True)
class BodyShape:
    """Segment lengths (m) and the 16 superquadric parts of a walker.

    The torso root (``torso_x/y/z`` of the pose) is the midpoint between the two hip joints. Joint
    offsets in the torso frame (x forward, y left, z up): hips at ``(0, +-hip_width_m/2, 0)``,
    shoulders at ``(0, +-shoulder_width_m/2, torso_length_m)``.

    Attributes
    ----------
    height_m : float
        Standing height, sole to vertex (m).
    thigh_m, shank_m : float
        Hip-knee and knee-ankle lengths (m).
    ankle_height_m : float
        Ankle joint above the sole (m).
    foot_length_m, heel_m : float
        Heel-to-toe length, and how far the heel is behind the ankle (m).
    upper_arm_m, forearm_m, hand_m : float
        Shoulder-elbow, elbow-wrist, wrist-fingertip lengths (m).
    hip_width_m, shoulder_width_m : float
        Distance between the two hip joint centres / the two shoulder joint centres (m).
    torso_length_m : float
        Hip joint line to shoulder joint line (m).
    neck_m, head_m : float
        Neck length (shoulder line to chin) and head length (chin to vertex) (m).
    parts : tuple of Part
        The 16 parts in :data:`PART_NAMES` order.
    """

    height_m: float = field(metadata=limits(0.0, lo_open=True))
    thigh_m: float = field(metadata=limits(0.0, lo_open=True))
    shank_m: float = field(metadata=limits(0.0, lo_open=True))
    ankle_height_m: float = field(metadata=limits(0.0, lo_open=True))
    foot_length_m: float = field(metadata=limits(0.0, lo_open=True))
    heel_m: float = field(metadata=limits(0.0, lo_open=True))
    upper_arm_m: float = field(metadata=limits(0.0, lo_open=True))
    forearm_m: float = field(metadata=limits(0.0, lo_open=True))
    hand_m: float = field(metadata=limits(0.0, lo_open=True))
    hip_width_m: float = field(metadata=limits(0.0, lo_open=True))
    shoulder_width_m: float = field(metadata=limits(0.0, lo_open=True))
    torso_length_m: float = field(metadata=limits(0.0, lo_open=True))
    neck_m: float = field(metadata=limits(0.0, lo_open=True))
    head_m: float = field(metadata=limits(0.0, lo_open=True))
    parts: tuple[Part, ...] = field(repr=False)
    #: Forward lean of the upper body about the hip line (rad): thorax, neck, head and the shoulder joints.
    trunk_lean_rad: float = ranged(0.0, -math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        validate(self)
        names = tuple(p.name for p in self.parts)
        if names != PART_NAMES:
            msg = f'body parts must be {PART_NAMES}, got {names}'
            raise ValueError(msg)

    @property
    def leg_length_m(self) -> float:
        """Hip joint to sole with the leg straight and vertical: thigh + shank + ankle height (m)."""
        return self.thigh_m + self.shank_m + self.ankle_height_m

    @property
    def hip_ankle_m(self) -> float:
        """Hip joint to ankle joint with the leg straight: thigh + shank (m)."""
        return self.thigh_m + self.shank_m

    @property
    def arm_length_m(self) -> float:
        """Shoulder joint to fingertip with the arm straight (m)."""
        return self.upper_arm_m + self.forearm_m + self.hand_m

    @property
    def standing_hip_height_m(self) -> float:
        """Height of the torso root above the floor when standing straight (m); equals the leg length."""
        return self.leg_length_m

    def part(self, name: str) -> Part:
        """The part called ``name``."""
        return self.parts[PART_NAMES.index(name)]

    @classmethod
    def from_height(cls, height_m: float = 1.75, *, width_scale: float = 1.0,
                    girth: tuple[float, float, float] = (1.0, 1.0, 1.0), leg_scale: float = 1.0,
                    trunk_lean_rad: float = 0.0) -> BodyShape:
        """A body of the given height with Winter's (Drillis-Contini) segment-length ratios.

        Parameters
        ----------
        height_m : float
            Standing height (m), > 0.
        width_scale : float
            Multiplies every girth (superquadric ``a1`` and ``a3``, and the joint spacings of hips and
            shoulders are kept); lengths are unchanged. > 0.
        girth : (3,) floats
            Further girth factors of the torso (thorax, pelvis, neck), the arms and the legs (thighs, shanks),
            times ``width_scale``; > 0.
        leg_scale : float
            Multiplies the thigh and shank lengths; the torso takes up the difference, so the height is kept. > 0.
        trunk_lean_rad : float
            Forward lean of the upper body (thorax, neck, head, shoulder joints) about the hip line (rad).

        Returns
        -------
        BodyShape
            Bodies are immutable and the same arguments build the same body, so the last 512 built are kept
            (the fitter asks for the same few bodies many times: the height measurement at every key frame).
        """
        args = (float(height_m), float(width_scale), tuple(float(g) for g in girth), float(leg_scale),
                float(trunk_lean_rad))
        return _body_from_height(*args) if cls is BodyShape else cls._build(*args)

    @classmethod
    def _build(cls, height_m: float, width_scale: float, girth: tuple[float, ...], leg_scale: float,
               trunk_lean_rad: float) -> BodyShape:
        if not (math.isfinite(height_m) and height_m > 0):
            msg = f'height_m must be finite and > 0, got {height_m}'
            raise ValueError(msg)
        for name, v in (('width_scale', width_scale), ('leg_scale', leg_scale), *(('girth', g) for g in girth)):
            if not (math.isfinite(v) and v > 0):
                msg = f'{name} must be finite and > 0, got {v}'
                raise ValueError(msg)
        if len(girth) != 3:
            msg = f'girth must have 3 factors (torso, arms, legs), got {girth!r}'
            raise ValueError(msg)
        H = float(height_m)
        r = {k: v * H for k, v in _WINTER.items()}
        if leg_scale != 1.0:  # longer legs, shorter torso: the height is kept
            r['torso'] -= (leg_scale - 1.0) * (r['thigh'] + r['shank'])
            r['thigh'] *= leg_scale
            r['shank'] *= leg_scale
            if r['torso'] <= 0:
                msg = f'leg_scale={leg_scale} leaves no torso'
                raise ValueError(msg)
        # Joint centres sit inside the body outline: hip joints ~ 0.55 of the hip (trochanteric) width
        # apart, shoulder joints one upper-arm radius inside the shoulder width on each side.
        hip_width = 0.55 * r['hip_width']
        arm_r = 0.026 * H
        shoulder_width = r['shoulder_width'] - 2 * arm_r
        torso = r['torso']
        neck, head = r['neck'], r['head']
        heel = 0.22 * r['foot_length']
        ankle = r['ankle']
        pelvis_lo, pelvis_hi = -0.035 * H, 0.10 * H
        thorax_lo, thorax_hi = pelvis_hi - 0.01 * H, torso + 0.025 * H
        ua, fa, hd = r['upper_arm'], r['forearm'], r['hand']
        th, sh = r['thigh'], r['shank']
        fl = r['foot_length']
        # (name, segment, superquadric a1 a2 a3 e1 e2 t1 t3, centre, axis)
        spec: list[tuple[str, str, tuple[float, ...], tuple[float, float, float], str]] = [
            ('head', 'torso', (0.055 * H, head / 2, 0.045 * H, 1.0, 1.0, 0.0, 0.0),
             (0.0, 0.0, torso + neck + head / 2), 'up'),
            ('neck', 'torso', (0.030 * H, 0.6 * neck + 0.01 * H, 0.028 * H, 1.0, 0.5, 0.0, 0.0),
             (0.0, 0.0, torso + neck / 2 + 0.01 * H), 'up'),
            ('thorax', 'torso', (0.062 * H, (thorax_hi - thorax_lo) / 2, r['shoulder_width'] / 2 - 0.01 * H,
                                 0.8, 0.5, 0.1, 0.12),
             (0.0, 0.0, (thorax_lo + thorax_hi) / 2), 'up'),
            ('pelvis', 'torso', (0.058 * H, (pelvis_hi - pelvis_lo) / 2, r['hip_width'] / 2, 0.8, 0.6, -0.05, -0.05),
             (0.0, 0.0, (pelvis_lo + pelvis_hi) / 2), 'up'),
        ]
        limbs = [
            ('upper_arm', 'upper_arm', (arm_r, ua / 2 + 0.01 * H, arm_r, 1.0, 0.6, 0.15, 0.15), (0.0, 0.0, -ua / 2), 'up'),
            ('forearm', 'forearm', (0.022 * H, fa / 2 + 0.008 * H, 0.022 * H, 1.0, 0.6, 0.25, 0.25),
             (0.0, 0.0, -fa / 2), 'up'),
            ('hand', 'forearm', (0.026 * H, hd / 2, 0.012 * H, 1.0, 0.7, 0.1, 0.1), (0.0, 0.0, -fa - hd / 2), 'up'),
            ('thigh', 'thigh', (0.048 * H, th / 2 + 0.015 * H, 0.045 * H, 1.0, 0.6, 0.3, 0.3), (0.0, 0.0, -th / 2), 'up'),
            ('shank', 'shank', (0.033 * H, sh / 2 + 0.01 * H, 0.031 * H, 1.0, 0.6, 0.3, 0.3), (0.0, 0.0, -sh / 2), 'up'),
            ('foot', 'foot', (ankle * 0.5, fl / 2, r['foot_width'] / 2, 0.5, 0.4, -0.2, 0.2),
             (fl / 2 - heel, 0.0, -ankle * 0.5), 'forward'),
        ]
        spec += [(f'{side}_{name}', f'{side}_{seg}', shape, centre, axis)
                 for name, seg, shape, centre, axis in limbs for side in ('l', 'r')]
        gt, ga, gl = (float(g) for g in girth)
        group = {'thorax': gt, 'pelvis': gt, 'neck': gt}
        for side in ('l', 'r'):
            group.update({f'{side}_upper_arm': ga, f'{side}_forearm': ga, f'{side}_hand': ga,
                          f'{side}_thigh': gl, f'{side}_shank': gl})
        widen = width_scale != 1.0 or (gt, ga, gl) != (1.0, 1.0, 1.0)
        lean = float(trunk_lean_rad)
        parts = []
        for name, seg, (a1, a2, a3, e1, e2, t1, t3), centre, axis in spec:
            if widen:  # depth and lateral half sizes (Superquadric.scaled_width)
                f = width_scale * group.get(name, 1.0)
                a1, a3 = a1 * f, a3 * f
            parts.append(Part(name, seg, Superquadric(a1, a2, a3, e1, e2, t1, t3), centre, axis=axis,
                              lean=lean if lean and name in ('head', 'neck', 'thorax') else 0.0))
        return cls(height_m=H, thigh_m=th, shank_m=sh, ankle_height_m=ankle, foot_length_m=r['foot_length'],
                   heel_m=heel, upper_arm_m=ua, forearm_m=fa, hand_m=hd, hip_width_m=hip_width,
                   shoulder_width_m=shoulder_width, torso_length_m=torso, neck_m=neck, head_m=head,
                   parts=tuple(parts), trunk_lean_rad=float(trunk_lean_rad))


@lru_cache(maxsize=512)
def _body_from_height(height_m: float, width_scale: float, girth: tuple[float, ...], leg_scale: float,
                      trunk_lean_rad: float) -> BodyShape:
    return BodyShape._build(height_m, width_scale, girth, leg_scale, trunk_lean_rad)
