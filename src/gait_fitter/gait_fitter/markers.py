"""RViz markers of the fitted body: one TRIANGLE_LIST mesh per superquadric part.

Each of the 16 parts (:data:`gait_fitter.body.PART_NAMES`) is a closed triangle mesh of its tapered
superquadric surface (:meth:`gait_fitter.body.Superquadric.surface_at`): ``n_theta`` latitudes from pole
to pole (the poles are single vertices) times ``n_phi`` longitudes, triangles wound counter-clockwise seen
from outside (outward normals). The mesh and its triangle index list are built once per body
(:class:`BodyMarkers`); a call only places the part-frame vertices with the forward kinematics
(:func:`gait_fitter.kinematics.forward_kinematics` ``part_transforms``) and expands the triangles.

Markers: ``ns`` (default ``'gait_body'``), ``id`` = the part's label id (1..16, :data:`PART_ID`), stable
across calls so every new array replaces the previous meshes (no DELETEALL needed);
``header.frame_id`` = the ground frame (``gait_ground``) and ``header.stamp`` = the given stamp (the image's),
identity pose, scale 1, one colour per part (left limbs blue-ish, right limbs red-ish), lifetime 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from gait_common.names import GROUND_FRAME
from gait_fitter.body import PART_ID, PART_NAMES, BodyShape, Superquadric
from gait_fitter.kinematics import forward_kinematics

#: RGBA (0..1) of each part.
PART_COLORS = {
    'head': (0.93, 0.76, 0.62, 1.0), 'neck': (0.90, 0.72, 0.58, 1.0),
    'thorax': (0.55, 0.60, 0.65, 1.0), 'pelvis': (0.35, 0.38, 0.42, 1.0),
    'l_upper_arm': (0.30, 0.50, 0.90, 1.0), 'r_upper_arm': (0.90, 0.35, 0.30, 1.0),
    'l_forearm': (0.40, 0.62, 0.95, 1.0), 'r_forearm': (0.95, 0.48, 0.40, 1.0),
    'l_hand': (0.55, 0.75, 1.00, 1.0), 'r_hand': (1.00, 0.62, 0.55, 1.0),
    'l_thigh': (0.20, 0.38, 0.80, 1.0), 'r_thigh': (0.80, 0.25, 0.20, 1.0),
    'l_shank': (0.28, 0.48, 0.88, 1.0), 'r_shank': (0.88, 0.35, 0.28, 1.0),
    'l_foot': (0.15, 0.28, 0.60, 1.0), 'r_foot': (0.60, 0.18, 0.15, 1.0),
}
#: Default mesh resolution (latitudes incl. poles, longitudes): 16 parts x 224 triangles.
DEFAULT_N_THETA = 9
DEFAULT_N_PHI = 16


def superquadric_mesh(sq: Superquadric, n_theta: int = DEFAULT_N_THETA,
                      n_phi: int = DEFAULT_N_PHI) -> tuple[np.ndarray, np.ndarray]:
    """A closed triangle mesh of a tapered superquadric, in its part frame.

    Parameters
    ----------
    sq : Superquadric
    n_theta : int
        Latitudes over [-pi/2, pi/2] including the two poles (>= 3).
    n_phi : int
        Longitudes over [-pi, pi) (>= 3).

    Returns
    -------
    vertices : ((n_theta - 2) * n_phi + 2, 3) array
        South pole, the rings, north pole (m).
    triangles : (2 * n_phi * (n_theta - 2), 3) int array
        Vertex indices, counter-clockwise seen from outside.
    """
    if n_theta < 3 or n_phi < 3:
        msg = f'need n_theta >= 3 and n_phi >= 3, got n_theta={n_theta}, n_phi={n_phi}'
        raise ValueError(msg)
    theta = np.linspace(-math.pi / 2, math.pi / 2, n_theta)
    phi = np.linspace(-math.pi, math.pi, n_phi, endpoint=False)
    rings = sq.surface_at(theta[1:-1, None], phi[None, :]).reshape(-1, 3)
    poles = sq.surface_at(np.array([-math.pi / 2, math.pi / 2]), np.zeros(2))
    vertices = np.concatenate([poles[:1], rings, poles[1:]])
    # Grid index (row i over all n_theta latitudes, column j) -> vertex index; pole rows collapse.
    n_rings = n_theta - 2
    grid = np.empty((n_theta, n_phi), dtype=np.int64)
    grid[0] = 0
    grid[1:-1] = 1 + np.arange(n_rings * n_phi).reshape(n_rings, n_phi)
    grid[-1] = 1 + n_rings * n_phi
    i, j = np.meshgrid(np.arange(n_theta - 1), np.arange(n_phi), indexing='ij')
    j1 = (j + 1) % n_phi
    a, b, c, d = grid[i, j], grid[i, j1], grid[i + 1, j1], grid[i + 1, j]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    keep = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    return vertices, tris[keep]


def _points_kwargs(xyz: Sequence[Sequence[float]]) -> list[Point]:
    return [Point(x=x, y=y, z=z) for x, y, z in xyz]


def _points_slots(xyz: Sequence[Sequence[float]]) -> list[Point]:
    # Fills the generated class's slots directly (what its property setters do when field checks are off):
    # ~5x faster than Point(x=, y=, z=) for the ~10^4 points of a body.
    new = Point.__new__
    out: list[Point] = []
    append = out.append
    for x, y, z in xyz:
        p = new(Point)
        p._x = x
        p._y = y
        p._z = z
        p._check_fields = False
        append(p)
    return out


def _choose_points_builder() -> Callable[[Sequence[Sequence[float]]], list[Point]]:
    """The slot fast path if this rosidl generation supports it (checked once), else the constructor."""
    if not {'_x', '_y', '_z', '_check_fields'} <= set(getattr(Point, '__slots__', ())):
        return _points_kwargs
    try:
        probe = [(0.25, -1.5, 3.0)]
        ok = _points_slots(probe)[0] == _points_kwargs(probe)[0] and _points_slots(probe)[0].y == -1.5
    except Exception:  # noqa: BLE001 - any failure of the fast path selects the safe one
        ok = False
    return _points_slots if ok else _points_kwargs


_make_points = _choose_points_builder()


def _stamp(stamp: Time | int | np.integer) -> Time:
    if isinstance(stamp, (int, np.integer)):
        sec, nsec = divmod(int(stamp), 1_000_000_000)
        return Time(sec=sec, nanosec=nsec)
    return Time(sec=int(stamp.sec), nanosec=int(stamp.nanosec))


class BodyMarkers:
    """Builds the 16-part mesh MarkerArray of a body; precomputes the meshes once.

    Parameters
    ----------
    body : BodyShape
    n_theta, n_phi : int
        Mesh resolution per part (see :func:`superquadric_mesh`).
    ns : str
        Marker namespace.
    alpha : float
        Opacity of every part (0..1).
    """

    def __init__(self, body: BodyShape, *, n_theta: int = DEFAULT_N_THETA, n_phi: int = DEFAULT_N_PHI,
                 ns: str = 'gait_body', alpha: float = 1.0) -> None:
        if not (0.0 <= alpha <= 1.0):
            msg = f'alpha must be in [0, 1], got {alpha}'
            raise ValueError(msg)
        self.body = body
        self.ns = ns
        self._vertices: list[np.ndarray] = []  # part frame, (V, 3) each
        self._corners: list[np.ndarray] = []   # triangle corner -> vertex index, (3T,) each
        for part in body.parts:
            v, t = superquadric_mesh(part.shape, n_theta, n_phi)
            self._vertices.append(v)
            self._corners.append(t.reshape(-1))
        self._colors = [PART_COLORS[name][:3] + (float(alpha),) for name in PART_NAMES]

    @property
    def triangles_per_part(self) -> int:
        """Triangles in each part's mesh."""
        return int(self._corners[0].size // 3)

    def part_points(self, pose: np.ndarray) -> list[np.ndarray]:
        """Triangle corners of each part in the ground frame, ``(3T, 3)`` each (consecutive triples)."""
        p = np.asarray(pose, dtype=float)
        if p.shape != (12,) or not np.all(np.isfinite(p)):
            msg = f'pose must be a finite (12,) array, got shape {p.shape}'
            raise ValueError(msg)
        T = forward_kinematics(p, self.body).part_transforms
        out: list[np.ndarray] = []
        for name, v, c in zip(PART_NAMES, self._vertices, self._corners, strict=True):
            M = T[name]
            out.append((v @ M[:3, :3].T + M[:3, 3])[c])
        return out

    def make(self, pose: np.ndarray, stamp: Time | int, frame_id: str = GROUND_FRAME) -> MarkerArray:
        """The MarkerArray of ``pose``.

        Parameters
        ----------
        pose : (12,) array
            :data:`gait_common.names.JOINT_NAMES` order.
        stamp : builtin_interfaces/Time or int
            Header stamp (copied), e.g. the image's; an int is nanoseconds.
        frame_id : str
            Header frame (default ``gait_ground``, the frame of the pose).
        """
        st = _stamp(stamp)
        arr = MarkerArray()
        for name, pts, rgba in zip(PART_NAMES, self.part_points(pose), self._colors, strict=True):
            m = Marker()
            m.header.frame_id = frame_id
            m.header.stamp = Time(sec=st.sec, nanosec=st.nanosec)
            m.ns = self.ns
            m.id = PART_ID[name]
            m.type = Marker.TRIANGLE_LIST
            m.action = Marker.ADD
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = 1.0
            m.color.r, m.color.g, m.color.b, m.color.a = rgba
            m.points = _make_points(pts.tolist())
            arr.markers.append(m)
        return arr


def body_markers(pose: np.ndarray, body: BodyShape, *, frame_id: str = GROUND_FRAME, stamp: Time | int,
                 ns: str = 'gait_body') -> MarkerArray:
    """One-shot :meth:`BodyMarkers.make` (rebuilds the meshes; keep a :class:`BodyMarkers` for a stream)."""
    return BodyMarkers(body, ns=ns).make(pose, stamp, frame_id)
