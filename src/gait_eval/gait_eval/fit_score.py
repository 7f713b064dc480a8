"""Score a `process` output against exact ground truth (a mocap_renders-style ``gt.json``).

    python -m gait_eval.fit_score OUT_BAG GT_JSON [--json]      # or: score_process_output(out_bag, gt_json)

``OUT_BAG`` is a rosbag2 directory, read with the message definitions it carries. ``GT_JSON`` is the
``gt.json`` of a folder laid out as ``../shared/data/mocap_renders/`` (see its README):
``person_frames``, ``key_frames`` / ``key_frames_dontcare``, ``footprints``, ``joints`` (sagittal angles in the
JointState convention, rad) and ``masks/NNNNN.png`` beside it. ``OUT_BAG`` is what ``process`` wrote for the bag
that ``import`` made of that folder's ``frames/`` and ``masks/`` (frames are matched by order: the imported
stamps differ from the original ones).

Scores, all over ``person_frames``:

- joint RMSE (deg) per column, per joint (left and right pooled), hip+knee and shoulder+elbow (pooled over their
  four columns), over the fitted frames. Left/right: the whole sequence is scored as fitted and with the legs
  and arms swapped, and the assignment with the lower summed squared error over every scored column is kept
  (one global choice: a fit that swaps the legs in the middle of a walk pays for it). A joint without truth
  (``joints`` lacks it) scores NaN;
- IoU of the published model mask against the input mask, mean over the person frames (a person frame without
  a fit counts 0) and over the fitted ones;
- key frames: precision / recall / F1 at +-``tol`` frames (one-to-one, nearest first). A detection matched to a
  ``key_frames_dontcare`` frame counts neither way, nor does one outside the person frames;
- footprints: a true footprint is found when a published one has its mid-stance frame within
  +-``FOOTPRINT_TOL_FRAMES`` and its image point within ``FOOTPRINT_TOL_HEIGHT`` of the person's height;
- the fitted factors from ``gait/status`` (kappa, every ``*_scale`` and ``*_offset`` field and the trunk lean (in degrees), height):
  median, min and max over the fitted person frames.

:func:`prior_true_phase` gives the normative curves at the ground-truth phase (no fitting),
:func:`model_bound` the motion model's per-joint scale and offset and one phase shift fitted to the truth itself
(the limit of the model class, not a method), and :func:`score_poses` scores any pose array the same way.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from gait_common import names

#: Limb columns scored, JointState order (JOINT_NAMES[4:]).
LIMBS = names.JOINT_NAMES[4:]
#: Joints reported (pooled left and right) and the two groups.
JOINTS = ('hip', 'knee', 'shoulder', 'elbow')
GROUPS = {'hip_knee': ('hip', 'knee'), 'shoulder_elbow': ('shoulder', 'elbow')}
#: Left/right pairs of column indices into LIMBS.
_PAIRS = ((0, 1), (2, 3), (4, 5), (6, 7))
#: gait_msgs/FrameStatus.OUTCOME_FITTED
OUTCOME_FITTED = 0
#: Key-frame tolerance (frames).
KEY_FRAME_TOL = 2
#: A true footprint is found by a published one within this many frames of its mid-stance ...
FOOTPRINT_TOL_FRAMES = 4
#: ... and within this fraction of the person's height (px) of its image point.
FOOTPRINT_TOL_HEIGHT = 0.1


def _joint_of(col: str) -> str:
    return col.split('_')[-1]


@dataclass
class GroundTruth:
    """The parts of a ``gt.json`` that scoring uses."""

    name: str
    n_frames: int
    person_frames: np.ndarray
    key_frames: list[int]
    key_frames_dontcare: list[int]
    footprints: list[dict]
    #: (n_frames, 8) limb angles (rad), LIMBS order; NaN where there is no truth (a missing joint or frame).
    angles: np.ndarray
    person_height_px: float = math.nan
    masks_dir: Path | None = None
    source: str = ''
    #: (n_frames,) bool: both feet on the floor, when the truth has it.
    double_support: np.ndarray | None = None

    @property
    def initial_contacts(self) -> list[int]:
        """First frame of each double-support interval (a heel strike), except one that starts at frame 0."""
        ds = self.double_support
        if ds is None:
            return []
        return [i for i in range(1, len(ds)) if ds[i] and not ds[i - 1]]

    @property
    def has(self) -> dict[str, bool]:
        """Which joints have truth."""
        return {j: bool(np.isfinite(self.angles[:, [k for k, c in enumerate(LIMBS) if _joint_of(c) == j]]).any())
                for j in JOINTS}


def load_ground_truth(gt_json: str | Path) -> GroundTruth:
    """Read a ``gt.json``; ``ValueError`` names what is missing."""
    p = Path(gt_json)
    try:
        g = json.loads(p.read_text())
    except (OSError, ValueError) as err:
        msg = f'cannot read ground truth {p}: {err}'
        raise ValueError(msg) from None
    for key in ('n_frames', 'key_frames', 'joints'):
        if key not in g:
            msg = f'{p}: no {key!r}'
            raise ValueError(msg)
    n = int(g['n_frames'])
    angles = np.full((n, 8), np.nan)
    j = g['joints']
    frames = np.asarray(j.get('frames', range(n)), int)
    for k, col in enumerate(LIMBS):
        v = j.get(col)
        if v is not None:
            angles[frames, k] = np.asarray(v, float)
    person = np.asarray(g.get('person_frames', range(n)), int)
    masks = p.parent / 'masks'
    ds = g.get('double_support')
    return GroundTruth(name=str(g.get('name', p.parent.name)), n_frames=n, person_frames=person,
                       key_frames=[int(k) for k in g['key_frames']],
                       key_frames_dontcare=[int(k) for k in g.get('key_frames_dontcare', [])],
                       footprints=list(g.get('footprints', [])), angles=angles,
                       person_height_px=float(g.get('person_height_px', math.nan)),
                       masks_dir=masks if masks.is_dir() else None, source=str(g.get('source', '')),
                       double_support=np.asarray(ds, bool) if ds is not None and len(ds) == n else None)


def _natural(path: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r'(\d+)', path.name)]


def load_masks(masks_dir: str | Path) -> list[np.ndarray]:
    """The PNG masks of a folder in natural name order, as bool arrays."""
    import cv2

    files = sorted(Path(masks_dir).glob('*.png'), key=_natural)
    out = []
    for f in files:
        m = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if m is None:
            msg = f'cannot read mask {f}'
            raise ValueError(msg)
        out.append(m > 127)
    return out


# ------------------------------------------------------------------------------------------------------
# Reading a process output


class Status(Protocol):
    """The fields of a gait_msgs/FrameStatus that the scores read (the factor fields by name)."""

    outcome: int
    timing: str


@dataclass
class FitOutput:
    """What ``process`` published, by input frame index."""

    #: frame index -> gait_msgs/FrameStatus
    statuses: dict[int, Status] = field(default_factory=dict)
    #: frame index -> (12,) JointState positions in JOINT_NAMES order
    poses: dict[int, np.ndarray] = field(default_factory=dict)
    #: frame index -> IoU of the model mask against the input mask (when masks were given)
    ious: dict[int, float] = field(default_factory=dict)
    key_frames: list[int] = field(default_factory=list)
    #: (peak frame index, x, y) of each published footprint
    footprints: list[tuple[int, float, float]] = field(default_factory=list)
    #: frame index -> model mask (bool), for the frames asked for
    model_masks: dict[int, np.ndarray] = field(default_factory=dict)


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool masks (NaN when both are empty)."""
    u = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / u) if u else math.nan


def _decoded(bag: str | Path, topics: list[str]):
    """``(topic, message)`` of ``topics`` in file order, decoded with the definitions the bag carries (rosbags),
    so a bag is read as it was written whatever the installed message packages are now."""
    from rosbags.highlevel import AnyReader

    want = {'/' + t.lstrip('/') for t in topics}
    try:
        with AnyReader([Path(bag)]) as reader:
            conns = [c for c in reader.connections if c.topic in want]
            for conn, _t, raw in reader.messages(connections=conns):
                yield conn.topic.lstrip('/'), reader.deserialize(raw, conn.msgtype)
    except Exception as err:  # noqa: BLE001 - rosbags raises several types; the message says what
        if isinstance(err, ValueError):
            raise
        msg = f'cannot read bag {bag}: {err}'
        raise ValueError(msg) from None


def masks_of_bag(bag: str | Path, topic: str = names.TOPIC_MASK) -> list[np.ndarray]:
    """The masks of an input bag (as ``import`` wrote them), in order, as bool arrays."""
    from gait_common.msgconv import mask_msg_to_bool

    return [mask_msg_to_bool(m) for _, m in _decoded(bag, [topic])]


def read_output(out_bag: str | Path, masks: list[np.ndarray] | None = None, *,
                keep_masks: set[int] | frozenset = frozenset()) -> FitOutput:
    """Read a ``process`` output; with ``masks`` (input masks, by frame index) the model-mask IoU of each frame.

    ``keep_masks``: frame indices whose model masks are kept in :attr:`FitOutput.model_masks` (for plots).
    """
    from gait_common.msgconv import mask_msg_to_bool

    out = FitOutput()
    joints: dict[int, np.ndarray] = {}
    model_masks = []  # matched to frame indices once every status is read
    for topic, msg in _decoded(out_bag, [names.TOPIC_STATUS, names.TOPIC_JOINT_STATES, names.TOPIC_MODEL_MASK,
                                         names.TOPIC_KEY_FRAMES, names.TOPIC_FOOTPRINTS]):
        if topic == names.TOPIC_MODEL_MASK:
            if masks is not None or keep_masks:
                model_masks.append(msg)
        elif topic == names.TOPIC_STATUS:
            out.statuses[int(msg.frame_index)] = msg
        elif topic == names.TOPIC_JOINT_STATES:
            pos = dict(zip(msg.name, msg.position, strict=False))
            joints[_stamp(msg)] = np.array([pos.get(n, math.nan) for n in names.JOINT_NAMES], float)
        elif topic == names.TOPIC_KEY_FRAMES:
            out.key_frames.append(int(msg.frame_index))
        elif topic == names.TOPIC_FOOTPRINTS:
            out.footprints.append((int(msg.peak_frame_index), float(msg.image_point.x), float(msg.image_point.y)))
    index_of = {_stamp(s): i for i, s in out.statuses.items()}
    out.poses = {index_of[s]: p for s, p in joints.items() if s in index_of}
    for msg in model_masks:
        i = index_of.get(_stamp(msg))
        if i is None:
            continue
        m = mask_msg_to_bool(msg)
        if masks is not None and i < len(masks):
            out.ious[i] = iou(m, masks[i])
        if i in keep_masks:
            out.model_masks[i] = m
    out.key_frames.sort()
    return out


# ------------------------------------------------------------------------------------------------------
# Scores


def swap_sides(a: np.ndarray) -> np.ndarray:
    """Limb angles ``(..., 8)`` with left and right exchanged."""
    b = np.array(a, dtype=float, copy=True)
    for i, j in _PAIRS:
        b[..., [i, j]] = b[..., [j, i]]
    return b


def _rmse(d: np.ndarray) -> float:
    d = d[np.isfinite(d)]
    return float(np.degrees(np.sqrt(np.mean(d ** 2)))) if d.size else math.nan


def score_poses(pred: np.ndarray, truth: np.ndarray) -> dict:
    """RMSE of predicted limb angles against truth, left/right resolved once for the whole sequence.

    Parameters
    ----------
    pred, truth : (N, 8) arrays
        Limb angles (rad), LIMBS order; NaN rows (not fitted) and NaN truth (no truth) are left out.

    Returns
    -------
    dict
        ``rmse`` {joint: deg} (left and right pooled), ``rmse_columns`` {column: deg}, ``hip_knee`` and
        ``shoulder_elbow`` (deg, pooled over their columns), ``swapped`` (bool), ``frames_scored``.
    """
    pred, truth = np.atleast_2d(np.asarray(pred, float)), np.atleast_2d(np.asarray(truth, float))
    if pred.shape != truth.shape or pred.shape[-1] != 8:
        msg = f'pred and truth must both have shape (N, 8), got {pred.shape} and {truth.shape}'
        raise ValueError(msg)
    d1, d2 = pred - truth, swap_sides(pred) - truth
    s1, s2 = np.nansum(d1 ** 2), np.nansum(d2 ** 2)
    swapped = bool(s2 < s1)
    d = d2 if swapped else d1
    cols = {c: _rmse(d[:, k]) for k, c in enumerate(LIMBS)}
    by_joint = {j: _rmse(d[:, [k for k, c in enumerate(LIMBS) if _joint_of(c) == j]]) for j in JOINTS}
    groups = {g: _rmse(d[:, [k for k, c in enumerate(LIMBS) if _joint_of(c) in js]]) for g, js in GROUPS.items()}
    scored = int(np.count_nonzero(np.isfinite(d).any(axis=1)))
    return {'rmse': by_joint, 'rmse_columns': cols, **groups, 'swapped': swapped, 'frames_scored': scored}


def match_key_frames(found: list[int], truth: list[int], *, dontcare: Sequence[int] = (), tol: int = KEY_FRAME_TOL,
                     lo: int | None = None, hi: int | None = None) -> dict:
    """One-to-one matching (nearest first) of detected key frames to the true ones within ``tol`` frames.

    A detection whose nearest unmatched target within ``tol`` is a don't-care frame, or that lies outside
    ``lo..hi``, counts neither way. Returns ``tp, fp, fn, precision, recall, f1``.
    """
    targets = [(t, False) for t in truth] + [(t, True) for t in dontcare]
    pairs = sorted((abs(f - t), i, k) for i, f in enumerate(found) for k, (t, _) in enumerate(targets)
                   if abs(f - t) <= tol)
    used_f, used_t = set(), set()
    tp = 0
    for _, i, k in pairs:
        if i in used_f or k in used_t:
            continue
        used_f.add(i)
        used_t.add(k)
        tp += 0 if targets[k][1] else 1
    fp = sum(1 for i, f in enumerate(found) if i not in used_f and (lo is None or f >= lo) and (hi is None or f <= hi))
    fn = len(truth) - tp
    p = tp / (tp + fp) if tp + fp else math.nan
    r = tp / (tp + fn) if tp + fn else math.nan
    f1 = 2 * tp / (2 * tp + fp + fn) if 2 * tp + fp + fn else math.nan
    return {'tp': tp, 'fp': fp, 'fn': fn, 'precision': p, 'recall': r, 'f1': f1}


def match_footprints(found: list[tuple[int, float, float]], truth: list[dict], *, height_px: float) -> dict:
    """True footprints found (frame within FOOTPRINT_TOL_FRAMES, point within FOOTPRINT_TOL_HEIGHT x height)."""
    tol_px = FOOTPRINT_TOL_HEIGHT * height_px if math.isfinite(height_px) else math.inf
    used, errs = set(), []
    for t in truth:
        best = None
        for i, (f, x, y) in enumerate(found):
            if i in used or abs(f - int(t['frame'])) > FOOTPRINT_TOL_FRAMES:
                continue
            e = math.hypot(x - float(t['x']), y - float(t['y']))
            if e <= tol_px and (best is None or e < best[1]):
                best = (i, e)
        if best is not None:
            used.add(best[0])
            errs.append(best[1])
    return {'found': len(errs), 'truth': len(truth), 'published': len(found),
            'error_px': float(np.mean(errs)) if errs else math.nan}


#: FrameStatus fields reported as factors, besides every ``*_scale`` and ``*_offset`` field and their ``*_sd``.
_FACTOR_FIELDS = ('kappa', 'person_height_m', 'trunk_lean', 'trunk_lean_sd')
#: Factor fields that are angles (rad in the message, reported in degrees as ``<field>_deg``).
_ANGLE_SUFFIXES = ('_offset', '_offset_sd', 'trunk_lean', 'trunk_lean_sd')


def _factor_fields(msg) -> list[str]:
    import dataclasses

    fs = [f.name for f in dataclasses.fields(msg)] if dataclasses.is_dataclass(msg) else \
        list(msg.get_fields_and_field_types())
    return [f for f in fs if f in _FACTOR_FIELDS or f.endswith(('_scale', '_offset', '_scale_sd', '_offset_sd'))]


def factors_of(statuses: list) -> dict[str, dict[str, float]]:
    """{field: {'median', 'min', 'max'}} of the factor fields of fitted FrameStatus messages (offsets, the trunk
    lean and their SDs, rad in the message, as ``<field>_deg`` in degrees)."""
    if not statuses:
        return {}
    out = {}
    for f in _factor_fields(statuses[0]):
        v = np.array([float(getattr(s, f)) for s in statuses])
        v = v[np.isfinite(v)]
        if f.endswith(_ANGLE_SUFFIXES):
            f, v = f + '_deg', np.degrees(v)
        out[f] = {'median': float(np.median(v)), 'min': float(v.min()), 'max': float(v.max())} if v.size else \
            {'median': math.nan, 'min': math.nan, 'max': math.nan}
    return out


def score_output(out: FitOutput, gt: GroundTruth) -> dict:
    """All scores of a read ``process`` output (see the module docstring)."""
    person = [int(i) for i in gt.person_frames]
    fitted = [i for i in person if i in out.statuses and out.statuses[i].outcome == OUTCOME_FITTED and i in out.poses]
    pred = np.full((len(person), 8), np.nan)
    for k, i in enumerate(person):
        if i in out.poses and i in fitted:
            pred[k] = out.poses[i][4:]
    res = score_poses(pred, gt.angles[person])
    res['frames'] = len(person)
    res['fitted'] = len(fitted)
    if out.ious:
        res['iou'] = float(np.mean([out.ious.get(i, 0.0) if i in fitted else 0.0 for i in person]))
        v = [out.ious[i] for i in fitted if i in out.ious]
        res['iou_fitted'] = float(np.mean(v)) if v else math.nan
    else:
        res['iou'] = res['iou_fitted'] = math.nan
    lo, hi = (min(person), max(person)) if person else (None, None)
    res['key_frames'] = dict(match_key_frames(out.key_frames, gt.key_frames, dontcare=gt.key_frames_dontcare,
                                              lo=lo, hi=hi), found=list(out.key_frames), truth=list(gt.key_frames))
    res['footprints'] = match_footprints(out.footprints, gt.footprints, height_px=gt.person_height_px)
    res['factors'] = factors_of([out.statuses[i] for i in fitted])
    res['timing'] = sorted({out.statuses[i].timing for i in fitted})
    return res


def score_process_output(out_bag: str | Path, gt_json: str | Path, *, masks_dir: str | Path | None = None) -> dict:
    """Score a ``process`` output against a ``gt.json`` (masks from ``masks_dir``, default ``masks/`` beside it)."""
    gt = load_ground_truth(gt_json)
    md = Path(masks_dir) if masks_dir is not None else gt.masks_dir
    masks = load_masks(md) if md is not None else None
    return score_output(read_output(out_bag, masks), gt)


# ------------------------------------------------------------------------------------------------------
# The prior at the true phase (no fitting)


def true_phase(gt: GroundTruth, *, at: str = 'key_frames') -> np.ndarray:
    """Gait phase of every frame from the truth: +0.5 at each key frame (``at='key_frames'``) or each initial
    contact (``at='contacts'``: the first frame of a double-support interval, the normative curves' phase 0),
    linear between them, extrapolated with the nearest interval before the first and after the last. Which one
    has the right leg leading is not known; the left/right resolution of the scoring absorbs that half cycle."""
    if at not in ('key_frames', 'contacts'):
        msg = f"at must be 'key_frames' or 'contacts', got {at!r}"
        raise ValueError(msg)
    k = np.asarray(sorted(gt.key_frames if at == 'key_frames' else gt.initial_contacts), float)
    if k.size < 2:
        msg = f'{gt.name}: need at least 2 {at.replace("_", " ")} for a phase, got {k.size}'
        raise ValueError(msg)
    kp = 0.5 * np.arange(k.size)
    t = np.arange(gt.n_frames, dtype=float)
    ph = np.interp(t, k, kp)
    ph = np.where(t < k[0], (t - k[0]) * 0.5 / (k[1] - k[0]), ph)
    return np.where(t > k[-1], kp[-1] + (t - k[-1]) * 0.5 / (k[-1] - k[-2]), ph)


def prior_true_phase(gt: GroundTruth, motion=None, *, at: str = 'key_frames') -> dict:
    """Scores of the normative curves (every factor 1, offset 0) at :func:`true_phase`: no fitting."""
    from gait_fitter.motion import MotionModel

    motion = motion or MotionModel.default()
    person = [int(i) for i in gt.person_frames]
    pred = motion.angles(true_phase(gt, at=at)[person])
    res = score_poses(pred, gt.angles[person])
    res.update(frames=len(person), fitted=len(person))
    return res


def model_bound(gt: GroundTruth, motion=None, *, at: str = 'key_frames', max_shift: float = 0.1,
                n_shifts: int = 41) -> dict:
    """The best the motion model can do on this walk: per-joint scale and offset and one phase shift fitted to the
    truth itself.

    For every shift ``s`` in ``linspace(-max_shift, max_shift, n_shifts)`` (cycles) added to :func:`true_phase`,
    and for the truth as it is and with its sides swapped, each curve ``j`` (hip, knee, shoulder, elbow) is fitted
    as ``angle = a_j * curve_j(phase + s) + b_j`` by linear least squares over both sides pooled (the left column
    against the curve half a cycle earlier), over the person frames where that column has truth. The shift and
    assignment with the least squared error summed over every column with truth are kept, and the fitted curves
    are scored with :func:`score_poses`.

    This uses the truth, so it is not a method: it is a lower bound of what any fitter with this motion model
    (a scale and an offset per joint, one phase shift for the sequence, kappa the hip scale) could score, on the
    grid of shifts searched (the elbow offset, which the motion model lacks, only makes the bound lower). What a
    fitter scores above it is estimation error; the bound itself is the error of the model class. Its summed
    squared error is never above that of :func:`prior_true_phase` (scale 1, offset 0 and shift 0 are among the
    candidates when ``n_shifts`` is odd), though one group alone can be.

    Parameters
    ----------
    gt : GroundTruth
        The truth (angles, person frames, key frames or contacts for the phase).
    motion : gait_fitter.motion.MotionModel, optional
        The motion model (default :meth:`MotionModel.default`).
    at : {'key_frames', 'contacts'}
        Where the phase comes from (:func:`true_phase`).
    max_shift : float
        Largest phase shift searched either way (cycles, >= 0).
    n_shifts : int
        Number of shifts on the grid (>= 1; odd includes 0).

    Returns
    -------
    dict
        The keys of :func:`prior_true_phase` and ``bound``: ``{'shift': s (cycles), 'hip': (scale, offset_deg),
        'knee': ..., 'shoulder': ..., 'elbow': ...}``; a joint without truth has NaN scale and offset and scores NaN.
    """
    from gait_fitter.motion import LEFT_PHASE_OFFSET, MotionModel

    if not (math.isfinite(max_shift) and max_shift >= 0):
        msg = f'max_shift must be a finite number >= 0, got {max_shift!r}'
        raise ValueError(msg)
    if int(n_shifts) != n_shifts or n_shifts < 1:
        msg = f'n_shifts must be an integer >= 1, got {n_shifts!r}'
        raise ValueError(msg)
    motion = motion or MotionModel.default()
    person = [int(i) for i in gt.person_frames]
    phase = true_phase(gt, at=at)[person]
    truth = gt.angles[person]
    options = (truth, swap_sides(truth))
    best: tuple[float, float, list[tuple[float, float]]] | None = None
    for s in np.linspace(-max_shift, max_shift, int(n_shifts)):
        right, left = motion.curves(phase + s), motion.curves(phase + s - LEFT_PHASE_OFFSET)
        for t in options:
            sse, fits = 0.0, []
            for j in range(len(JOINTS)):
                x = np.concatenate([left[:, j], right[:, j]])
                y = np.concatenate([t[:, 2 * j], t[:, 2 * j + 1]])
                ok = np.isfinite(y)
                if not ok.any():
                    fits.append((math.nan, math.nan))
                    continue
                A = np.stack([x[ok], np.ones(int(ok.sum()))], axis=1)
                (a, b), *_ = np.linalg.lstsq(A, y[ok], rcond=None)
                sse += float(np.sum((A @ (a, b) - y[ok]) ** 2))
                fits.append((float(a), float(b)))
            if best is None or sse < best[0]:
                best = (sse, float(s), fits)
    assert best is not None  # n_shifts >= 1
    _, shift, fits = best
    sc, off = ([0.0 if math.isnan(f[k]) else f[k] for f in fits] for k in (0, 1))  # a joint without truth: 0
    pred = motion.angles(phase + shift, hip_scale=sc[0], knee_scale=sc[1], shoulder_scale=sc[2], elbow_scale=sc[3],
                         hip_offset=off[0], knee_offset=off[1], shoulder_offset=off[2])
    pred[:, 6:8] += off[3]  # the elbow offset: the motion model has none, the bound fits one like the others
    res = score_poses(pred, truth)
    res.update(frames=len(person), fitted=len(person))
    res['bound'] = {'shift': shift, **{j: (f[0], math.degrees(f[1])) for j, f in zip(JOINTS, fits, strict=True)}}
    return res


# ------------------------------------------------------------------------------------------------------


def _fmt(v, spec='.1f') -> str:
    return 'n/a' if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def summary_lines(res: dict) -> list[str]:
    """A few human-readable lines of a :func:`score_output` result."""
    r = res['rmse']
    lines = [f'fitted:         {res["fitted"]}/{res["frames"]} person frames'
             + (' (left/right swapped)' if res['swapped'] else ''),
             f'hip+knee:       {_fmt(res["hip_knee"])} deg RMSE (hip {_fmt(r["hip"])}, knee {_fmt(r["knee"])})',
             f'shoulder+elbow: {_fmt(res["shoulder_elbow"])} deg RMSE (shoulder {_fmt(r["shoulder"])}, '
             f'elbow {_fmt(r["elbow"])})']
    if 'iou' in res:
        lines.append(f'IoU:            {_fmt(res["iou"], ".3f")} (fitted frames {_fmt(res.get("iou_fitted"), ".3f")})')
    if 'key_frames' in res:
        k = res['key_frames']
        lines.append(f'key frames:     F1(+-{KEY_FRAME_TOL}) {_fmt(k["f1"], ".2f")} (tp {k["tp"]}, fp {k["fp"]}, '
                     f'fn {k["fn"]}; found {k["found"]}, true {k["truth"]})')
    if 'footprints' in res:
        f = res['footprints']
        lines.append(f'footprints:     {f["found"]}/{f["truth"]} found ({f["published"]} published, '
                     f'error {_fmt(f["error_px"])} px)')
    if res.get('factors'):
        lines.append('factors:        ' + ', '.join(
            f'{k} {_fmt(v["median"], ".3f")}' + (f' [{_fmt(v["min"], ".2f")}..{_fmt(v["max"], ".2f")}]'
                                                 if v['max'] - v['min'] > 1e-9 else '')
            for k, v in res['factors'].items()))
    return lines


def _jsonable(o):
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, np.generic):
        return o.item()
    return o


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='fit_score', description=__doc__.splitlines()[0])
    ap.add_argument('out_bag', help='the output of `process` (a rosbag2 directory)')
    ap.add_argument('gt_json', help='gt.json of a mocap_renders-style folder')
    ap.add_argument('--masks', default=None, help='input masks folder (default: masks/ beside gt.json)')
    ap.add_argument('--json', action='store_true', help='print the whole result as JSON')
    ap.add_argument('--prior', action='store_true', help='also score the prior at the true phase (no fitting)')
    args = ap.parse_args(argv)
    try:
        res = score_process_output(args.out_bag, args.gt_json, masks_dir=args.masks)
        prior = prior_true_phase(load_ground_truth(args.gt_json)) if args.prior else None
    except ValueError as err:
        print(f'fit_score: error: {err}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(_jsonable({'fit': res, **({'prior_true_phase': prior} if prior else {})}), indent=1))
        return 0
    for line in summary_lines(res):
        print(line)
    if prior is not None:
        print(f'prior at the true phase (no fitting): hip+knee {_fmt(prior["hip_knee"])}, shoulder+elbow '
              f'{_fmt(prior["shoulder_elbow"])} deg')
    return 0


if __name__ == '__main__':
    sys.exit(main())
