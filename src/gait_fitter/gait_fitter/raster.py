"""Compiled kernels of the silhouette renderer and the template alignment (numba, compiled once and cached).

The renderer's hot path: the body's forward kinematics and the projection of every part's surface samples
(:func:`project`), the convex hull of each part's image (:func:`hulls_packed`, gift wrapping on the float32-rounded
points) and its edges moved inward by half a pixel in fixed point (:func:`inset_fixed`), which
``cv2.fillConvexPoly`` then fills (``SilhouetteRenderer``); and the template alignment's window (:func:`slide_reach`)
and its choice of slide from the overlaps ``cv2.matchTemplate`` counts (:func:`best_slide`).

Every function is plain numpy-typed Python that numba compiles (``cache=True``: the machine code is kept beside
the module, or in numba's user cache, so a process pays the compile time once per machine). With
``NUMBA_DISABLE_JIT=1`` the same code runs as Python (slow; for debugging).
"""

from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError as err:  # pragma: no cover - depends on the installation
    msg = ('gait_fitter needs numba for its render kernels: `make setup` installs it; on an apt-installed ROS, '
           '`pip install numba==0.68.1 llvmlite==0.50.0` (the versions requirements.txt pins)')
    raise ImportError(msg) from err

#: Parts whose nearest sample is closer than this to the camera plane are not drawn (m).
MIN_DEPTH_M = 1e-3

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _link(T: np.ndarray, k: int, a: float, x: float, y: float, z: float) -> None:
    """``T[k] = Trans(x, y, z) S(a)``: a rotation ``a`` about the segment's lateral (y) axis after a shift."""
    c, s = math.cos(a), math.sin(a)
    T[k, 0, 0], T[k, 0, 1], T[k, 0, 2], T[k, 0, 3] = c, 0.0, -s, x
    T[k, 1, 0], T[k, 1, 1], T[k, 1, 2], T[k, 1, 3] = 0.0, 1.0, 0.0, y
    T[k, 2, 0], T[k, 2, 1], T[k, 2, 2], T[k, 2, 3] = s, 0.0, c, z
    T[k, 3, 0], T[k, 3, 1], T[k, 3, 2], T[k, 3, 3] = 0.0, 0.0, 0.0, 1.0


@_jit
def _mul(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    for i in range(4):
        for j in range(4):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j] + A[i, 3] * B[3, j]


@_jit
def segments(pose: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Segment frame -> ground ``(11, 4, 4)`` in ``kinematics.SEGMENT_ORDER`` for one pose ``(12,)``.

    ``dims``: half hip width, half shoulder width, shoulder x and z in the torso frame, thigh, shank and upper
    arm lengths (m); the chain of ``kinematics.forward_kinematics``.
    """
    T = np.zeros((11, 4, 4))
    L = np.zeros((10, 4, 4))
    c, s = math.cos(pose[3]), math.sin(pose[3])
    T[0, 0, 0], T[0, 0, 1], T[0, 0, 3] = c, -s, pose[0]
    T[0, 1, 0], T[0, 1, 1], T[0, 1, 3] = s, c, pose[1]
    T[0, 2, 2], T[0, 2, 3], T[0, 3, 3] = 1.0, pose[2], 1.0
    hw, sw, sx, sz, th, sh, ua = dims[0], dims[1], dims[2], dims[3], dims[4], dims[5], dims[6]
    _link(L, 0, pose[4], 0.0, hw, 0.0)  # left hip
    _link(L, 1, -pose[6], 0.0, 0.0, -th)  # left knee
    _link(L, 2, pose[6] - pose[4], 0.0, 0.0, -sh)  # left ankle (foot level)
    _link(L, 3, pose[8], sx, sw, sz)  # left shoulder
    _link(L, 4, pose[10], 0.0, 0.0, -ua)  # left elbow
    _link(L, 5, pose[5], 0.0, -hw, 0.0)
    _link(L, 6, -pose[7], 0.0, 0.0, -th)
    _link(L, 7, pose[7] - pose[5], 0.0, 0.0, -sh)
    _link(L, 8, pose[9], sx, -sw, sz)
    _link(L, 9, pose[11], 0.0, 0.0, -ua)
    for side in range(2):
        b, lb = 1 + 5 * side, 5 * side
        _mul(T[0], L[lb], T[b])  # thigh
        _mul(T[b], L[lb + 1], T[b + 1])  # shank
        _mul(T[b + 1], L[lb + 2], T[b + 2])  # foot
        _mul(T[0], L[lb + 3], T[b + 3])  # upper arm
        _mul(T[b + 3], L[lb + 4], T[b + 4])  # forearm
    return T


@_jit
def project(pose: np.ndarray, dims: np.ndarray, seg_of_part: np.ndarray, points: np.ndarray,
            P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(uv (K, M, 2), depth (K, M))`` of every part's samples ``points (K, M, 3)`` (segment frames) at ``pose``.

    ``P`` (3, 4) maps ground points to pixel-homogeneous coordinates with the -0.5 shift of OpenCV's pixel centres;
    ``uv`` is in the corner-origin convention (``+ 0.5``).
    """
    T = segments(pose, dims)
    K, M = points.shape[0], points.shape[1]
    uv = np.empty((K, M, 2))
    z = np.empty((K, M))
    A = np.empty((3, 4))
    for i in range(K):
        S = T[seg_of_part[i]]
        for r in range(3):
            for j in range(4):
                A[r, j] = P[r, 0] * S[0, j] + P[r, 1] * S[1, j] + P[r, 2] * S[2, j] + P[r, 3] * S[3, j]
        for m in range(M):
            x, y, w = points[i, m, 0], points[i, m, 1], points[i, m, 2]
            hx = A[0, 0] * x + A[0, 1] * y + A[0, 2] * w + A[0, 3]
            hy = A[1, 0] * x + A[1, 1] * y + A[1, 2] * w + A[1, 3]
            hz = A[2, 0] * x + A[2, 1] * y + A[2, 2] * w + A[2, 3]
            d = max(hz, MIN_DEPTH_M)
            uv[i, m, 0] = hx / d + 0.5
            uv[i, m, 1] = hy / d + 0.5
            z[i, m] = hz
    return uv, z


@_jit
def hull(u: np.ndarray, v: np.ndarray, out: np.ndarray) -> int:
    """Convex hull of the points ``(u, v)`` by gift wrapping, counter-clockwise in (u right, v down) pixels as
    seen on screen, collinear points dropped; writes the vertex indices to ``out`` and returns their count."""
    n = u.shape[0]
    start = 0
    for i in range(1, n):
        if u[i] < u[start] or (u[i] == u[start] and v[i] < v[start]):
            start = i
    h, p = 0, start
    while h < n:
        out[h] = p
        h += 1
        q = (p + 1) % n
        for i in range(n):
            if i == p:
                continue
            cr = (u[q] - u[p]) * (v[i] - v[p]) - (v[q] - v[p]) * (u[i] - u[p])
            if cr < 0.0 or (cr == 0.0 and (u[i] - u[p]) ** 2 + (v[i] - v[p]) ** 2
                            > (u[q] - u[p]) ** 2 + (v[q] - v[p]) ** 2):
                q = i
        p = q
        if u[p] == u[start] and v[p] == v[start]:
            break
    return h


@_jit
def hulls_packed(uv: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Convex hull of each drawable part's image, its vertices rounded to float32 first: ``(vertices (n, 2), sizes,
    parts)``, packed in part order; ``parts`` are the drawn parts (no sample closer than :data:`MIN_DEPTH_M` to the
    camera plane)."""
    K, M = z.shape
    V = np.empty((K * (M + 1), 2))
    sizes = np.zeros(K, np.int64)
    parts = np.zeros(K, np.int64)
    u32 = np.empty(M)
    v32 = np.empty(M)
    idx = np.empty(M + 1, np.int64)
    n, kept = 0, 0
    for i in range(K):
        zmin = z[i, 0]
        for m in range(1, M):
            zmin = min(zmin, z[i, m])
        if not zmin > MIN_DEPTH_M:
            continue
        for m in range(M):
            u32[m] = np.float32(uv[i, m, 0])
            v32[m] = np.float32(uv[i, m, 1])
        nh = hull(u32, v32, idx)
        for k in range(nh):
            V[n + k, 0] = u32[idx[k]]
            V[n + k, 1] = v32[idx[k]]
        sizes[kept] = nh
        parts[kept] = i
        n += nh
        kept += 1
    return V[:n], sizes[:kept], parts[:kept]


@_jit
def inset_fixed(V: np.ndarray, sizes: np.ndarray, d: float, off_x: float, off_y: float,
                scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Move every edge of each convex polygon (packed ``V``, ``sizes``) inward by ``d``; the moved vertices in fixed
    point, ``rint((W - off) * scale)`` as int32, and a per-polygon flag (False: thinner than ``2 d``, collapsed)."""
    N, P = V.shape[0], sizes.shape[0]
    W = np.empty((N, 2))
    fixed = np.empty((N, 2), np.int32)
    ok = np.zeros(P, np.bool_)
    eo = np.empty((N, 2))
    e = 0
    for p in range(P):
        n = sizes[p]
        area2 = 0.0
        for k in range(n):
            a, b = e + k, e + (k + 1) % n
            area2 += V[a, 0] * V[b, 1] - V[a, 1] * V[b, 0]
        sign = 1.0 if area2 >= 0 else -1.0
        for k in range(n):
            a, b = e + k, e + (k + 1) % n
            ex, ey = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1]
            ln = max(math.hypot(ex, ey), 1e-9)
            eo[a, 0], eo[a, 1] = ex / ln, ey / ln
        for k in range(n):
            a, q = e + k, e + (k - 1) % n
            nxo, nyo = -eo[a, 1] * sign, eo[a, 0] * sign
            nxi, nyi = -eo[q, 1] * sign, eo[q, 0] * sign
            kk = d / max(1.0 + nxi * nxo + nyi * nyo, 0.2)
            W[a, 0] = V[a, 0] + kk * (nxi + nxo)
            W[a, 1] = V[a, 1] + kk * (nyi + nyo)
        area2w = 0.0
        for k in range(n):
            a, b = e + k, e + (k + 1) % n
            area2w += W[a, 0] * W[b, 1] - W[a, 1] * W[b, 0]
        ok[p] = n >= 3 and area2 * area2w > 0 and abs(area2w) < abs(area2)
        for k in range(n):
            a = e + k
            fixed[a, 0] = np.int32(np.rint((W[a, 0] - off_x) * scale))
            fixed[a, 1] = np.int32(np.rint((W[a, 1] - off_y) * scale))
        e += n
    return fixed, ok


@_jit
def box(uv: np.ndarray, z: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    """``(x0, y0, w, h)``: the integer box of every sample in front of the camera plane, ``margin`` pixels wider
    (``(0, 0, 0, 0)`` when none is)."""
    umin, umax, vmin, vmax = math.inf, -math.inf, math.inf, -math.inf
    K, M = z.shape
    for i in range(K):
        for m in range(M):
            if z[i, m] > MIN_DEPTH_M:
                umin, umax = min(umin, uv[i, m, 0]), max(umax, uv[i, m, 0])
                vmin, vmax = min(vmin, uv[i, m, 1]), max(vmax, uv[i, m, 1])
    if umin > umax:
        return 0, 0, 0, 0
    x0, y0 = int(math.floor(umin)) - margin, int(math.floor(vmin)) - margin
    return x0, y0, max(1, int(math.ceil(umax)) + margin - x0), max(1, int(math.ceil(vmax)) + margin - y0)


@_jit
def _columns(m: np.ndarray) -> np.ndarray:
    mh, mw = m.shape
    cols = np.zeros(mw, np.int64)
    for r in range(mh):
        for c in range(mw):
            if m[r, c]:
                cols[c] += 1
    return cols


@_jit
def slide_reach(m: np.ndarray, bx: int, s_area: int, s_cx: float, reach_px: int) -> tuple[int, int]:
    """``(left, right)`` reach in pixels of the slides of the model mask ``m`` (at image column ``bx``): ``reach_px``
    either way, and further toward the slide that puts the model's centroid on the silhouette's (``s_cx``, search
    pixels; not with an empty silhouette, ``s_area`` 0)."""
    cols = _columns(m)
    total, mom = 0, 0.0
    for c in range(cols.shape[0]):
        total += cols[c]
        mom += cols[c] * (c + 0.5)
    g = 0
    if s_area > 0:
        gf = s_cx - (bx + mom / max(1, total))
        g = int(round(gf)) if math.isfinite(gf) else 0
    return reach_px + max(0, -g), reach_px + max(0, g)


@_jit
def best_slide(inter: np.ndarray, m: np.ndarray, wx0: int, img_w: int, s_area: int) -> tuple[float, int, float]:
    """The best of the slides whose overlaps with the silhouette are ``inter`` (slide ``s`` puts the model mask
    ``m``'s first column at image column ``wx0 + s``): ``(rqi, s, sub-pixel refinement)``.

    The union follows from the areas, the model's pixels outside the image (``0 .. img_w``) not counted. A plateau
    of equal RQI resolves to its middle; a single best slide is refined by a parabola through its neighbours.
    """
    n = inter.shape[0]
    cols = _columns(m)
    mw = cols.shape[0]
    csum = np.zeros(mw + 1)
    for c in range(mw):
        csum[c + 1] = csum[c] + cols[c]
    iou = np.zeros(n)
    for s in range(n):
        left = wx0 + s  # image column of the model's first column
        lo = min(max(-left, 0), mw)
        hi = max(min(max(img_w - left, 0), mw), lo)
        union = csum[hi] - csum[lo] + s_area - inter[s]
        iou[s] = inter[s] / max(union, 1e-9) if union > 0 else 0.0
    k = 0
    for s in range(1, n):
        if iou[s] > iou[k]:
            k = s
    best = iou[k]
    if best <= 0.0:
        return 0.0, 0, 0.0
    lo, hi = k, k
    while lo > 0 and iou[lo - 1] >= best - 1e-9:
        lo -= 1
    while hi < n - 1 and iou[hi + 1] >= best - 1e-9:
        hi += 1
    k, sub = (lo + hi) // 2, 0.0
    if lo == hi and 0 < k < n - 1:
        a, b, c_ = iou[k - 1], iou[k], iou[k + 1]
        den = a - 2.0 * b + c_
        if den < 0.0:
            sub = 0.5 * (a - c_) / den
    return best, k, sub


@_jit
def slide_ppm(pose: np.ndarray, P: np.ndarray) -> float:
    """Image columns per metre of a slide of the torso root along the heading (signed), through ``P``."""
    c, s = math.cos(pose[3]), math.sin(pose[3])
    X0, Y0, Z0 = pose[0], pose[1], pose[2]
    X1, Y1 = X0 + 0.1 * c, Y0 + 0.1 * s
    z0 = max(P[2, 0] * X0 + P[2, 1] * Y0 + P[2, 2] * Z0 + P[2, 3], 1e-9)
    z1 = max(P[2, 0] * X1 + P[2, 1] * Y1 + P[2, 2] * Z0 + P[2, 3], 1e-9)
    u0 = (P[0, 0] * X0 + P[0, 1] * Y0 + P[0, 2] * Z0 + P[0, 3]) / z0
    u1 = (P[0, 0] * X1 + P[0, 1] * Y1 + P[0, 2] * Z0 + P[0, 3]) / z1
    return (u1 - u0) / 0.1


__all__ = ['MIN_DEPTH_M', 'best_slide', 'box', 'hull', 'hulls_packed', 'inset_fixed', 'project', 'segments',
           'slide_ppm', 'slide_reach']
