#!/usr/bin/env python3
"""Benchmark of gait_fitter.fitting: accuracy, RQI evaluations and CPU time (printed, never asserted).

Synthetic: rendered walks with known joint angles; key frames at the nearest whole frame (as a detector
would give them) and footprints at mid-stance, both confirmed ``--lag`` frames late (online).
CASIA-B (optional, ``--casia``): masks by background subtraction against the empty-room video, key frames
from a stand-in detector (local maxima of the feet-region width = double support), no footprints.

    PYTHONPATH=src/gait_common:src/gait_fitter python src/gait_fitter/tools/bench_fitting.py [--casia DIR]
"""

from __future__ import annotations

import argparse
import ast
import time
from pathlib import Path

import numpy as np

from gait_common.camera import CameraModel
from gait_fitter.fitting import CycleInfo, FitInput, FitterConfig, FootprintInfo, GaitFitter, KeyFrameInfo
from gait_fitter.render import SilhouetteRenderer, rqi
from gait_fitter.synthesis import synthesize_walk

CASES = [
    dict(kappa=1.0, knee_scale=1.0, shoulder_scale=1.0, elbow_scale=1.0, direction=1, start_phase=0.1),
    dict(kappa=1.15, knee_scale=1.2, shoulder_scale=1.5, elbow_scale=0.8, direction=1, start_phase=0.3),
    dict(kappa=0.9, knee_scale=0.85, shoulder_scale=0.6, elbow_scale=1.3, direction=-1, start_phase=0.65),
]


def synthetic_inputs(walk, cam, masks, lag: int, footprints: bool):
    stamps = (walk.times * 1e9).astype(np.int64)
    fps = []
    if footprints:
        for f in walk.footprints:
            if f.first_frame < 0 or f.last_frame - f.first_frame < 4:
                continue
            peak = (f.first_frame + f.last_frame) // 2
            uv, _ = cam.project(np.r_[f.xy, 0.0])
            fps.append(FootprintInfo(peak, int(stamps[peak]), (float(uv[0]), float(uv[1])), f.first_frame,
                                     f.last_frame, (float(f.xy[0]), float(f.xy[1]))))
    for n in range(walk.n_frames):
        kfs = tuple(KeyFrameInfo(int(k), int(stamps[k])) for k in walk.key_frame_indices if k <= n - lag)[-8:]
        fpi = tuple(f for f in fps if f.peak_frame_index <= n - lag)[-8:]
        yield FitInput(n, int(stamps[n]), masks[n], CycleInfo(kfs, fpi, None))


def mirrored(pose):
    """The same pose with the legs / arms swapped (the lateral left-right ambiguity)."""
    p = pose.copy()
    for i in (4, 6, 8, 10):
        p[..., [i, i + 1]] = p[..., [i + 1, i]]
    return p


def load_fitting(path: str):
    """A GaitFitter module from a file (e.g. an older fitting.py: ``git show HEAD~1:.../fitting.py > /tmp/f.py``)."""
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location('fitting_compare', path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules['fitting_compare'] = mod
    spec.loader.exec_module(mod)
    return mod


def score(res, walk, masks):
    ok = [x for x in res if x.fitted]
    P = np.array([x.pose for x in ok])
    G = walk.poses[[x.frame_index for x in ok]]
    e1 = np.sqrt(np.mean((P - G) ** 2, axis=0))
    e2 = np.sqrt(np.mean((mirrored(P) - G) ** 2, axis=0))
    err = e1 if e1[4:].sum() <= e2[4:].sum() else e2
    iou = float(np.mean([rqi(x.model_mask, masks[x.frame_index]) for x in ok]))
    return err, iou, len(ok)


def run_timed(fitter, inputs):
    """Results, total CPU (s) and the CPU of the slowest single step() call (s; flush() at the end excluded)."""
    res, worst, t_all = [], 0.0, time.process_time()
    for inp in inputs:
        t0 = time.process_time()
        res += fitter.step(inp)
        worst = max(worst, time.process_time() - t0)
    res += fitter.flush()
    return res, time.process_time() - t_all, worst


def report_synthetic(args) -> None:
    cam = CameraModel.default(args.width, args.height)
    print(f'== synthetic: {args.width}x{args.height}, {args.frames} frames at 25 fps, depth 5 m, lag {args.lag}; '
          'CPU per frame (mean / worst step), RMSE hip/knee/shoulder/elbow [deg] (max of l/r), IoU')
    paper = dict(key_frame_time_range_s=0.0, phase_search=0.0, position_search_m=0.0, tune_width=False)
    untuned = dict(paper, tune_factors=False)
    variants = [('keyframe', None, {}), ('keyframe/paper-only', None, paper),
                ('untuned prior', None, untuned)]
    if args.per_frame:
        variants.append(('per_frame', None, dict(mode='per_frame')))
    if args.compare:
        variants.append(('keyframe [compare]', load_fitting(args.compare), {}))
    for v in args.variant:
        name, _, kv = v.partition(':')
        kw = {}
        for item in filter(None, kv.split(';')):
            k, _, val = item.partition('=')
            kw[k] = ast.literal_eval(val)
        variants.append((name, None, kw))
    total = {}
    for ci, case in enumerate(CASES):
        if args.cases and ci not in args.cases:
            continue
        walk = synthesize_walk(n_frames=args.frames, fps=25.0, height_m=1.75, depth_y_m=5.0, **case)
        r = SilhouetteRenderer(walk.body, cam)
        masks = [r.render(p) for p in walk.poses]
        print(f'-- case {ci}: {case}')
        for name, mod, kw in variants:
            fit_mod = mod or __import__('gait_fitter.fitting', fromlist=['x'])
            cfg = fit_mod.FitterConfig(footprint_foot_fraction=walk.body.heel_m / walk.body.foot_length_m, **kw)
            fitter = fit_mod.GaitFitter(cfg, cam)
            inputs = [fit_mod.FitInput(i.frame_index, i.stamp_ns, i.mask, fit_mod.CycleInfo(
                tuple(fit_mod.KeyFrameInfo(k.frame_index, k.stamp_ns) for k in i.cycle.key_frames),
                tuple(fit_mod.FootprintInfo(f.peak_frame_index, f.stamp_ns, f.image_point, f.first_frame_index,
                                            f.last_frame_index, f.floor_xy) for f in i.cycle.footprints), None))
                for i in synthetic_inputs(walk, cam, masks, args.lag, True)]
            res, cpu, worst = run_timed(fitter, inputs)
            err, iou, n_ok = score(res, walk, masks)
            deg = np.degrees(err)
            row = (1e3 * cpu / len(res), 1e3 * worst, deg[4:6].max(), deg[6:8].max(), deg[8:10].max(),
                   deg[10:12].max(), iou)
            total.setdefault(name, []).append(row)
            print(f'  {name:22s} cpu {row[0]:7.1f} ms/frame (worst step {row[1]:6.0f} ms)  hip {row[2]:4.1f} knee '
                  f'{row[3]:4.1f} shoulder {row[4]:4.1f} elbow {row[5]:4.1f} deg  IoU {iou:.3f}  torso x/z '
                  f'{err[0]:.3f}/{err[2]:.3f} m  fitted {n_ok}/{len(res)}  factors '
                  f'{"/".join(f"{v:.2f}" for v in fitter.factors)}  renders {fitter.stats["renders"]}')
    print('-- mean over the cases')
    ref = np.mean(total['keyframe'], axis=0)
    for name, rows in total.items():
        m = np.mean(rows, axis=0)
        print(f'  {name:22s} cpu {m[0]:7.1f} ms/frame (worst step {m[1]:6.0f} ms)  hip {m[2]:4.1f} knee {m[3]:4.1f} '
              f'shoulder {m[4]:4.1f} elbow {m[5]:4.1f} deg  IoU {m[6]:.3f}   cpu ratio to keyframe {m[0] / ref[0]:6.2f}'
              f'  IoU ratio {m[6] / ref[6]:.3f}')


# ------------------------------------------------------------------------------------------------------
def casia_masks(path: Path, bkgrd: Path):
    import cv2

    cap = cv2.VideoCapture(str(bkgrd))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f.astype(np.float32))
    bg = np.median(np.stack(frames), axis=0)
    cap = cv2.VideoCapture(str(path))
    masks = []
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    while True:
        ok, f = cap.read()
        if not ok:
            break
        d = np.abs(f.astype(np.float32) - bg).max(axis=2)
        m = (d > 30).astype(np.uint8)
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, kernel)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, kernel, iterations=2)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(m)
        if n > 1:
            k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            m = lab == k
        else:
            m = m > 0
        masks.append(m)
    return masks


def feet_width_key_frames(masks, min_gap: int = 6):
    """Stand-in key-frame detector: local maxima of the width of the lowest 10 % of the silhouette."""
    w = []
    for m in masks:
        rows = np.flatnonzero(m.any(axis=1))
        if rows.size < 20 or m.sum() < 300:
            w.append(np.nan)
            continue
        y0, y1 = rows[0], rows[-1]
        low = m[y1 - max(2, (y1 - y0) // 10):y1 + 1]
        cols = np.flatnonzero(low.any(axis=0))
        w.append(cols[-1] - cols[0] if cols.size else np.nan)
    w = np.array(w, float)
    ws = np.convolve(np.nan_to_num(w), np.ones(3) / 3, mode='same')
    ks = []
    for i in range(2, len(w) - 2):
        if np.isnan(w[i - 2:i + 3]).any():
            continue
        if ws[i] == ws[max(0, i - min_gap // 2):i + min_gap // 2 + 1].max() and (not ks or i - ks[-1] >= min_gap):
            ks.append(i)
    return ks


def report_casia(args) -> None:
    d = Path(args.casia)
    bk = d / '001-bkgrd-090.avi'
    if not bk.exists():
        print(f'== CASIA: {bk} not found, skipped')
        return
    print('== CASIA-B 001, 90 deg, masks by background subtraction, stand-in key frames, no footprints')
    for vid in sorted(d.glob('001-nm-0*-090.avi')):
        masks = casia_masks(vid, bk)
        kfs = feet_width_key_frames(masks)
        stamps = [int(i * 40e6) for i in range(len(masks))]
        paper = dict(key_frame_time_range_s=0.0, phase_search=0.0, position_search_m=0.0, tune_width=False)
        for mode, kw in [('keyframe', {}), ('paper-only', paper)] + ([('per_frame', {})] if args.per_frame else []):
            fitter = GaitFitter(FitterConfig(mode='keyframe' if mode == 'paper-only' else mode, min_person_px=300,
                                             **kw))
            inputs = []
            for n, m in enumerate(masks):
                kk = tuple(KeyFrameInfo(k, stamps[k]) for k in kfs if k <= n - args.lag)[-8:]
                # the key-frame stage reports the half period once it has seen two valleys
                hp = (kk[-1].stamp_ns - kk[0].stamp_ns) * 1e-9 / (len(kk) - 1) if len(kk) >= 2 else None
                inputs.append(FitInput(n, stamps[n], m, CycleInfo(kk, (), hp)))
            res, cpu, worst = run_timed(fitter, inputs)
            ok = [x for x in res if x.fitted]
            iou = [rqi(x.model_mask, masks[x.frame_index]) for x in ok]
            print(f'  {vid.name} {mode:10s} frames {len(res)} fitted {len(ok)} key frames {kfs}  mean IoU '
                  f'{np.mean(iou) if iou else float("nan"):.3f}  cpu/frame {1e3 * cpu / len(res):.1f} ms (worst step '
                  f'{1e3 * worst:.0f} ms)  '
                  f'height {fitter.person_height_m:.2f}  factors {np.round(fitter.factors, 2)}')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--frames', type=int, default=60)
    ap.add_argument('--width', type=int, default=320)
    ap.add_argument('--height', type=int, default=240)
    ap.add_argument('--lag', type=int, default=3)
    ap.add_argument('--no-per-frame', dest='per_frame', action='store_false')
    ap.add_argument('--casia', default=str(Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'casia_b_090'))
    ap.add_argument('--no-synthetic', dest='synthetic', action='store_false')
    ap.add_argument('--cases', type=int, nargs='*', default=[], help='synthetic case numbers (default: all)')
    ap.add_argument('--compare', default='', help='also run keyframe mode of this fitting.py (before/after)')
    ap.add_argument('--variant', action='append', default=[],
                    help="extra keyframe config 'name:field=value;field=value' (repeatable)")
    args = ap.parse_args()
    if args.synthetic:
        report_synthetic(args)
    if args.casia:
        report_casia(args)


if __name__ == '__main__':
    main()
