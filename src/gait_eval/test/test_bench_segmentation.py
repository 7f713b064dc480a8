"""Scoring helpers of bench_segmentation (pure functions and a lossless clip round trip: no import, no process)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gait_eval.bench_segmentation import (
    CONTROL,
    Run,
    iou_stats,
    jitter_masks,
    mask_iou,
    perturb,
    summarise,
    write_perturbed_clip,
)


def test_perturb_scales_each_channel_rounds_and_clips():
    f = np.array([[[100, 200, 250], [0, 1, 3]]], np.uint8)
    assert perturb(f, (1.15, 1.15, 1.15)).tolist() == [[[115, 230, 255], [0, 1, 3]]]
    assert perturb(f, (1.10, 1.00, 0.90)).tolist() == [[[110, 200, 225], [0, 1, 3]]]
    assert perturb(f, (0.85, 0.85, 0.85)).dtype == np.uint8


def test_perturbed_clip_is_written_losslessly(tmp_path):
    from gait_tracker.segmentation import read_video

    rng = np.random.default_rng(0)
    src, dst = tmp_path / 'src.avi', tmp_path / 'dst.avi'
    frames = [rng.integers(0, 256, (48, 64, 3), dtype=np.uint8) for _ in range(3)]
    import cv2

    vw = cv2.VideoWriter(str(src), cv2.VideoWriter_fourcc(*'FFV1'), 25.0, (64, 48))
    if not vw.isOpened():
        pytest.skip('OpenCV cannot write FFV1 here')
    for f in frames:
        vw.write(f)
    vw.release()
    assert write_perturbed_clip(src, dst, (0.85, 0.85, 0.85)) == 3
    back = read_video(dst)
    for a, b in zip(back, frames, strict=True):
        assert np.array_equal(a, perturb(b, (0.85, 0.85, 0.85)))


def test_mask_iou_and_stats_skip_frames_where_both_are_empty():
    a = np.zeros((10, 10), bool)
    b = a.copy()
    a[2:6, 2:6] = True  # 16 px
    b[2:6, 2:4] = True  # 8 px inside a
    assert mask_iou(a, b) == 0.5
    assert math.isnan(mask_iou(np.zeros_like(a), np.zeros_like(a)))
    mean, low, n = iou_stats([a, a, np.zeros_like(a)], [b, a, np.zeros_like(a)])
    assert (mean, low, n) == (0.75, 0.5, 2)
    assert math.isnan(iou_stats([np.zeros_like(a)], [np.zeros_like(a)])[0])
    # Frames where neither mask reaches the person size do not count (a sliver at the border).
    sliver = np.zeros((100, 100), bool)
    sliver[0:2, 0:2] = True  # 0.04 % of the frame
    person = np.zeros((100, 100), bool)
    person[20:60, 40:60] = True
    assert iou_stats([sliver, person], [np.zeros_like(sliver), person]) == (1.0, 1.0, 1)
    with pytest.raises(ValueError, match='2 masks against 1'):
        iou_stats([a, a], [a])


def test_jitter_flips_only_boundary_pixels_and_is_seeded():
    m = np.zeros((60, 60), bool)
    m[10:50, 20:40] = True
    (j,) = jitter_masks([m], 0.1, seed=3)
    changed = j ^ m
    # The one-pixel band on both sides of the rectangle's outline (4-neighbours).
    band = np.zeros_like(m)
    band[9:51, 19:41] = True
    band[11:49, 21:39] = False
    band[9, 19] = band[9, 40] = band[50, 19] = band[50, 40] = False  # the outer corners are no 4-neighbours
    assert changed.any() and not (changed & ~band).any()
    assert 0.97 < mask_iou(j, m) < 0.995
    assert np.array_equal(jitter_masks([m], 0.1, seed=3)[0], j)


def _run(walk, setting, f1, rqi, iou=1.0, warned=False):
    return Run(walk, setting, f1=f1, rqi=rqi, iou_mean=iou, warnings=['x'] if warned else [])


def test_summarise_compares_each_walk_with_its_reference():
    runs = [_run('a', 'reference', 1.0, 0.70), _run('b', 'reference', 1.0, 0.60),
            _run('a', 'dark', 1.0, 0.72), _run('b', 'dark', 1.0, 0.56),
            _run('a', 'none', 1.0, 0.69), _run('b', 'none', 0.8, 0.61, warned=True),
            _run('a', CONTROL, 1.0, 0.70), _run('b', CONTROL, 1.0, 0.60)]
    s = summarise(runs)
    dark = s['dark']
    assert dark['drqi'] == pytest.approx([0.02, -0.04])
    assert dark['mean_drqi'] == pytest.approx(-0.01) and dark['max_abs_drqi'] == pytest.approx(0.04)
    assert dark['f1_all'] and dark['rqi_ok'] and not dark['rqi_each_ok']
    assert not s['none']['f1_all'] and s['none']['warned'] == 1
    assert s['none']['rqi_ok'] and s['none']['rqi_each_ok']
    assert s['reference']['mean_drqi'] == 0.0
