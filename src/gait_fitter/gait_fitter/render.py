"""Fast silhouette and part-label rendering of the superquadric body through a pinhole camera.

Each part's surface is sampled once (in its segment frame). A render transforms the samples with the forward
kinematics, projects them, and fills the convex hull of each part's image with ``cv2.fillConvexPoly`` (sub-pixel,
``shift`` = 4 fractional bits). Tapered superquadrics with ``e1, e2 <= 1`` are (near) convex, and the projection of a
convex body is the convex hull of its projected surface, so the hull is the part's silhouette up to the sampling
density. The kinematics, the projection, the hulls and their fixed-point vertices are compiled kernels
(:mod:`gait_fitter.raster`).

Pixel convention (``docs/design.md``): ``uv`` has its origin at the top-left pixel corner, so the
centre of pixel (row i, column j) is ``(j + 0.5, i + 0.5)``; a pixel is set when its centre is inside.
"""

from __future__ import annotations

from functools import cache, lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from gait_common.camera import CameraModel
from gait_fitter import raster
from gait_fitter.body import BodyShape, Part
from gait_fitter.kinematics import SEGMENT_ORDER, shoulder_line

_SHIFT = 4
_SCALE = float(1 << _SHIFT)
# cv2.fillConvexPoly also fills pixels whose centres lie up to half a pixel outside the polygon; moving
# every edge inward by half a pixel makes "pixel set <=> its centre is inside the part's image" hold.
_INSET_PX = 0.5
#: Parts whose nearest sample is closer than this to the camera plane are not drawn (m).
MIN_DEPTH_M = raster.MIN_DEPTH_M

FloatArray = NDArray[np.float64]


@lru_cache(maxsize=1024)
def _segment_samples(part: Part, n_theta: int, n_phi: int) -> FloatArray:
    """Surface samples ``(n_theta * n_phi, 3)`` of ``part`` in its segment frame (parts are immutable, and the
    searches build bodies that share most of them: kept)."""
    M = part.mount()
    pts: FloatArray = part.shape.surface_points(n_theta, n_phi) @ M[:3, :3].T + M[:3, 3]
    pts.flags.writeable = False
    return pts


def _fill_silhouette(img: np.ndarray, uv: np.ndarray, z: np.ndarray, x0: int, y0: int) -> None:
    """Fill every drawable part's inset hull (:mod:`gait_fitter.raster`) into ``img``, whose pixel (0, 0) is image
    pixel (row ``y0``, column ``x0``), with 1."""
    V, sizes, _ = raster.hulls_packed(uv, z)
    fixed, ok = raster.inset_fixed(V, sizes, _INSET_PX, x0 + 0.5, y0 + 0.5, _SCALE)
    e = 0
    for n, good in zip(sizes.tolist(), ok.tolist(), strict=True):
        if good:
            cv2.fillConvexPoly(img, fixed[e:e + n], 1, lineType=cv2.LINE_8, shift=_SHIFT)
        e += n


def _check_roi(roi: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    if len(roi) != 4:
        msg = f'roi must be (x0, y0, width, height), got {roi!r}'
        raise ValueError(msg)
    x0, y0, w, h = (int(v) for v in roi)
    if w <= 0 or h <= 0:
        msg = f'roi width and height must be > 0, got {w}x{h}'
        raise ValueError(msg)
    return x0, y0, w, h


class SilhouetteRenderer:
    """Render the body's silhouette or per-part labels for a pose.

    Parameters
    ----------
    body : BodyShape
    camera : CameraModel
    n_theta, n_phi : int
        Surface samples per part (latitude, longitude). The defaults keep the hull area within about
        1 % of the analytic one for ellipsoid-like parts.
    """

    def __init__(self, body: BodyShape, camera: CameraModel, *, n_theta: int = 9, n_phi: int = 24) -> None:
        self.body = body
        self.camera = camera
        self.shape = (camera.height, camera.width)
        #: (16, M, 3) surface samples of every part in its segment frame.
        self.points: FloatArray = np.stack([_segment_samples(part, n_theta, n_phi) for part in body.parts])
        sx, sz = shoulder_line(body)
        #: The body's dimensions as :func:`gait_fitter.raster.segments` reads them.
        self.dims = np.array([body.hip_width_m / 2, body.shoulder_width_m / 2, sx, sz, body.thigh_m, body.shank_m,
                               body.upper_arm_m])
        #: Index into :data:`~gait_fitter.kinematics.SEGMENT_ORDER` of each part's segment.
        self.seg_of_part = np.array([SEGMENT_ORDER.index(part.segment) for part in body.parts])
        # Fold the camera into one 3x4 matrix: pixel-homogeneous = P @ [X, 1], with the -0.5 shift from
        # the corner-origin uv convention to OpenCV's pixel-centre drawing coordinates.
        Kc = camera.K.copy()
        Kc[0, 2] -= 0.5
        Kc[1, 2] -= 0.5
        self.P = np.ascontiguousarray(Kc @ np.hstack([camera.R_cw, camera.t_cw[:, None]]))

    # -- geometry ------------------------------------------------------------------------------------
    @staticmethod
    def pose_array(pose: np.ndarray) -> FloatArray:
        """``pose`` as the contiguous float64 ``(12,)`` array the kernels read (``ValueError`` if not 12 values)."""
        p = np.ascontiguousarray(pose, dtype=np.float64)
        if p.shape != (12,):
            msg = f'pose must have shape (12,), got {p.shape}'
            raise ValueError(msg)
        return p

    def project(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project every part's surface samples.

        Parameters
        ----------
        pose : (12,) array

        Returns
        -------
        uv : (16, M, 2) array
            Pixel coordinates (corner-origin convention of ``docs/design.md``).
        depth : (16, M) array
            Camera z (m).
        """
        return raster.project(self.pose_array(pose), self.dims, self.seg_of_part, self.points, self.P)

    def bbox(self, pose: np.ndarray, *, margin_px: int = 0) -> tuple[int, int, int, int]:
        """Integer ROI ``(x0, y0, width, height)`` holding the whole projected body (may exceed the image)."""
        uv, z = self.project(pose)
        x0, y0, w, h = raster.box(uv, z, int(margin_px))
        return (x0, y0, w, h) if w else (0, 0, 1, 1)

    # -- rendering -----------------------------------------------------------------------------------
    def _draw(self, pose: np.ndarray, roi: tuple[int, int, int, int] | None, labels: bool) -> np.ndarray:
        if roi is None:
            x0, y0, (h, w) = 0, 0, self.shape
        else:
            x0, y0, w, h = _check_roi(roi)
        img = np.zeros((h, w), np.uint8)
        uv, z = self.project(pose)
        if not labels:
            _fill_silhouette(img, uv, z, x0, y0)
            return img
        V, sizes, parts = raster.hulls_packed(uv, z)
        fixed, ok = raster.inset_fixed(V, sizes, _INSET_PX, x0 + 0.5, y0 + 0.5, _SCALE)
        ends = np.cumsum(sizes)
        hull_of = {int(i): k for k, i in enumerate(parts)}
        for i in np.argsort(-z.mean(axis=1)):  # far to near
            k = hull_of.get(int(i))
            if k is not None and ok[k]:
                cv2.fillConvexPoly(img, fixed[ends[k] - sizes[k]:ends[k]], int(i) + 1, lineType=cv2.LINE_8,
                                   shift=_SHIFT)
        return img

    def render(self, pose: np.ndarray, *, roi: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Silhouette mask of the body.

        Parameters
        ----------
        pose : (12,) array
            Pose in :data:`gait_common.names.JOINT_NAMES` order.
        roi : (x0, y0, width, height), optional
            Render only this window of the image (pixels); the result then has shape ``(height, width)``
            and pixel (0, 0) is image pixel (y0, x0).

        Returns
        -------
        mask : (H, W) bool array
        """
        return self._draw(pose, roi, labels=False).view(bool)

    def render_roi(self, pose: np.ndarray, roi: tuple[int, int, int, int]) -> np.ndarray:
        """Same as ``render(pose, roi=roi)``."""
        return self.render(pose, roi=roi)

    def render_in_box(self, pose: np.ndarray, *, margin_px: int = 1) -> tuple[np.ndarray, int, int]:
        """Silhouette inside the body's own bounding box (one projection for box and hulls; for RQI searches).

        Same pixels as :meth:`render` with ``roi=bbox(pose, margin_px=margin_px)``.

        Returns
        -------
        mask : (h, w) bool array
        x0, y0 : int
            Image pixel (column, row) of ``mask[0, 0]``; the box may extend beyond the image.
        """
        m, x0, y0 = self.render_in_box_u8(pose, margin_px=margin_px)
        return m.view(bool), x0, y0

    def render_in_box_u8(self, pose: np.ndarray, *, margin_px: int = 1) -> tuple[np.ndarray, int, int]:
        """:meth:`render_in_box` with the mask as uint8 0 / 1 (what :mod:`gait_fitter.raster` reads)."""
        uv, z = self.project(pose)
        x0, y0, w, h = raster.box(uv, z, int(margin_px))
        if w == 0:
            return np.zeros((1, 1), np.uint8), 0, 0
        img = np.zeros((h, w), np.uint8)
        _fill_silhouette(img, uv, z, x0, y0)
        return img, x0, y0

    def render_labels(self, pose: np.ndarray, *, roi: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Part-label image: 0 background, ``k`` for part ``PART_NAMES[k - 1]`` (1..16).

        Parts are painted far to near (by mean camera depth of their samples), so nearer parts
        overwrite farther ones.

        Returns
        -------
        labels : (H, W) uint8 array
        """
        return self._draw(pose, roi, labels=True)


@cache
def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels of the silhouette render and the template alignment now,
    with the argument types the fitter uses, so that a node's first frames do not wait for them (once per
    process; a few seconds on a machine's first run, well under one after)."""
    r = SilhouetteRenderer(BodyShape.from_height(1.7), CameraModel.default(64, 48), n_theta=3, n_phi=4)
    pose = np.zeros(12)
    pose[1], pose[2] = 5.0, 0.9
    m, bx, _ = r.render_in_box_u8(pose)
    raster.slide_ppm(pose, r.P)
    lp, rp = raster.slide_reach(m, bx, 1, 0.5, 1)
    raster.best_slide(np.zeros(lp + rp + 1, np.float32), m, bx - lp, r.shape[1], 1)


def rqi(model_mask: np.ndarray, silhouette: np.ndarray) -> float:
    """Registration quality index of the paper: overlap / (model + silhouette - overlap).

    Parameters
    ----------
    model_mask, silhouette : (H, W) bool arrays
        Rendered model and observed silhouette (non-zero = inside).

    Returns
    -------
    float
        In [0, 1]; 1 for identical non-empty masks, 0 when both are empty.
    """
    a = np.asarray(model_mask)
    b = np.asarray(silhouette)
    if a.shape != b.shape or a.ndim != 2:
        msg = f'model_mask and silhouette must be 2-D of the same shape, got {a.shape} and {b.shape}'
        raise ValueError(msg)
    a = a.astype(bool, copy=False)
    b = b.astype(bool, copy=False)
    inter = np.count_nonzero(a & b)
    union = np.count_nonzero(a) + np.count_nonzero(b) - inter
    return inter / union if union else 0.0
