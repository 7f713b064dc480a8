"""Rendered walks written as footage folders with ground truth, in the layout of ``../shared/data/mocap_renders``.

A folder holds ``frames/NNNNN.jpg``, ``masks/NNNNN.png`` (0 / 255), ``camera.yaml`` (ROS camera_calibration
format) and ``gt.json`` (``person_frames``, ``key_frames`` / ``key_frames_dontcare``, ``footprints``,
``joints`` in the JointState convention, rad), so that ``ros2 run gait_bringup import`` takes it as a user's
footage and ``gait_eval.fit_score`` scores a ``process`` output against it:

    ros2 run gait_bringup import DIR/frames --masks DIR/masks --camera-info DIR/camera.yaml --fps FPS -o BAG

:func:`write_capsule_folder` draws a :class:`gait_sim.capsule_render.CapsuleWalk` (a body that is not the
fitter's); :func:`write_synthetic_folder` draws a :class:`gait_sim.synthesis.SyntheticWalk` with the fitter's own
body and motion model, which is only good as a regression check of the fitter against itself.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike

from gait_common.camera import CameraModel

#: Limb joints of ``gt.json`` (JointState names).
LIMB_JOINTS = ('l_p_hip', 'r_p_hip', 'l_knee', 'r_knee', 'l_p_shoulder', 'r_p_shoulder', 'l_elbow', 'r_elbow')


def camera_yaml(camera: CameraModel, *, name: str = 'render') -> str:
    """The camera's intrinsics as a ROS camera_calibration YAML (no distortion)."""
    K = camera.K
    fx, fy, cx, cy = (float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))

    def mat(rows, cols, data):
        return f'  rows: {rows}\n  cols: {cols}\n  data: [{", ".join(f"{v:.6f}" for v in data)}]\n'

    return (f'image_width: {camera.width}\nimage_height: {camera.height}\ncamera_name: {name}\n'
            f'camera_matrix:\n{mat(3, 3, [fx, 0, cx, 0, fy, cy, 0, 0, 1])}'
            f'distortion_model: plumb_bob\ndistortion_coefficients:\n{mat(1, 5, [0] * 5)}'
            f'rectification_matrix:\n{mat(3, 3, [1, 0, 0, 0, 1, 0, 0, 0, 1])}'
            f'projection_matrix:\n{mat(3, 4, [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0])}')


def _touches_border(m: np.ndarray) -> bool:
    return bool(m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())


def write_render_folder(path: str | Path, frames: Iterable[tuple[np.ndarray, np.ndarray]], camera: CameraModel, *,
                        fps: float, angles: np.ndarray, key_frames: list[int], key_frames_dontcare: list[int],
                        footprints: list[dict], name: str, source: str, key_frame_rule: str = '',
                        double_support: ArrayLike | None = None, arms: bool = True, jpeg_quality: int = 95) -> dict:
    """Write frames, masks, ``camera.yaml`` and ``gt.json``; returns the ground truth written.

    Parameters
    ----------
    frames : iterable of (bgr (H, W, 3) uint8, mask (H, W) bool)
    angles : (N, 8) array
        Limb angles (rad) in :data:`LIMB_JOINTS` order.
    double_support : (N,) bool array, optional
        Both feet on the floor (written as ``double_support``, 0 / 1).
    arms : bool
        False leaves the shoulder and elbow truth out (the arms are not scored).

    ``person_frames`` are the frames whose silhouette is not empty and does not touch the image border;
    ``person_height_px`` is the median silhouette height over them.
    """
    out = Path(path)
    (out / 'frames').mkdir(parents=True, exist_ok=True)
    (out / 'masks').mkdir(parents=True, exist_ok=True)
    person, heights, n = [], [], 0
    for i, (img, mask) in enumerate(frames):
        if img.shape[:2] != (camera.height, camera.width) or mask.shape != img.shape[:2]:
            msg = f'frame {i} is {img.shape[1]}x{img.shape[0]} (mask {mask.shape}), the camera {camera.width}x{camera.height}'
            raise ValueError(msg)
        cv2.imwrite(str(out / 'frames' / f'{i:05d}.jpg'), img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        cv2.imwrite(str(out / 'masks' / f'{i:05d}.png'), mask.astype(np.uint8) * 255)
        if mask.any() and not _touches_border(mask):
            person.append(i)
            ys = np.flatnonzero(mask.any(axis=1))
            heights.append(int(ys[-1] - ys[0] + 1))
        n += 1
    a = np.asarray(angles, float)
    if a.shape != (n, 8):
        msg = f'angles must have shape ({n}, 8) for {n} frames, got {a.shape}'
        raise ValueError(msg)
    joints: dict[str, list] = {'frames': list(range(n))}
    for k, j in enumerate(LIMB_JOINTS):
        if arms or k < 4:
            joints[j] = [round(float(v), 6) for v in a[:, k]]
    K = camera.K
    gt = {'name': name, 'source': source, 'fps': float(fps), 'width': camera.width, 'height': camera.height,
          'n_frames': n, 'person_frames': person,
          'person_height_px': float(np.median(heights)) if heights else math.nan,
          'key_frames': [int(k) for k in key_frames], 'key_frames_dontcare': [int(k) for k in key_frames_dontcare],
          'key_frame_rule': key_frame_rule, 'footprints': footprints, 'joints': joints,
          **({'double_support': [int(v) for v in np.asarray(double_support, bool)]} if double_support is not None
             else {}),
          'camera': {'fx': float(K[0, 0]), 'fy': float(K[1, 1]), 'cx': float(K[0, 2]), 'cy': float(K[1, 2]),
                     'height_m': camera.height_m, 'pitch_rad': camera.pitch_rad},
          'files': {'frames': 'frames/%05d.jpg', 'masks': 'masks/%05d.png (0 / 255)', 'camera': 'camera.yaml'}}
    (out / 'camera.yaml').write_text(camera_yaml(camera, name=name))
    (out / 'gt.json').write_text(json.dumps(gt, indent=1))
    return gt


def write_capsule_folder(path: str | Path, cw, camera: CameraModel, *, name: str, fps: float | None = None,
                         rng_seed: int = 0, noise_sigma: float = 2.0) -> dict:
    """A :class:`gait_sim.capsule_render.CapsuleWalk` drawn by :func:`~gait_sim.capsule_render.render_capsule_frames`."""
    from gait_sim import capsule_render as cr

    keys, dontcare = cr.key_frames(cw)
    return write_render_folder(
        path, cr.render_capsule_frames(cw, camera, rng_seed=rng_seed, noise_sigma=noise_sigma), camera,
        fps=fps or cw.fps, angles=cw.angles, key_frames=keys, key_frames_dontcare=dontcare,
        footprints=cr.footprints(cw, camera), name=name, double_support=cr.contacts(cw).all(axis=1),
        source=f'{cw.source} drawn by gait_sim.capsule_render',
        key_frame_rule='max ankle separation along the heading inside each double-support interval')


def write_synthetic_folder(path: str | Path, walk, camera: CameraModel, *, name: str, rng_seed: int = 0) -> dict:
    """A :class:`gait_sim.synthesis.SyntheticWalk` drawn with the fitter's own body (a regression case only)."""
    from gait_sim.synthesis import render_frames

    n = walk.n_frames
    keys = [int(k) for k in walk.key_frame_indices if 0 < k < n - 1]
    dontcare = [int(k) for k in walk.key_frame_indices if k <= 0 or k >= n - 1]
    prints = []
    for f in walk.footprints:
        if f.first_frame <= 0 or f.last_frame >= n - 1:
            continue
        uv, _ = camera.project(np.r_[f.xy, 0.0])
        prints.append({'frame': int((f.first_frame + f.last_frame) // 2), 'x': round(float(uv[0]), 2),
                       'y': round(float(uv[1]), 2), 'foot': f.side})
    return write_render_folder(path, render_frames(walk, camera, textured=True, rng_seed=rng_seed), camera,
                               fps=walk.fps, angles=walk.poses[:, 4:], key_frames=keys, key_frames_dontcare=dontcare,
                               footprints=prints, name=name,
                               source='gait_sim.synthesis (the fitter\'s own body and motion model)',
                               key_frame_rule='the frame nearest each phase 0 / 0.5 of the synthesis')
