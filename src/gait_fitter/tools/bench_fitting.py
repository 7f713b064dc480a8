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


def run(fitter, inputs):
    t0 = time.process_time()
    res = []
    for inp in inputs:
        res += fitter.step(inp)
    res += fitter.flush()
    return res, time.process_time() - t0


def mirrored(pose):
    """The same pose with the legs / arms swapped (the lateral left-right ambiguity)."""
    p = pose.copy()
    for i in (4, 6, 8, 10):
        p[..., [i, i + 1]] = p[..., [i + 1, i]]
    return p


def report_synthetic(args) -> None:
    cam = CameraModel.default(args.width, args.height)
    print(f'== synthetic: {args.width}x{args.height}, {args.frames} frames at 25 fps, depth 5 m, lag {args.lag}')
    for case in CASES:
        walk = synthesize_walk(n_frames=args.frames, fps=25.0, height_m=1.75, depth_y_m=5.0, **case)
        r = SilhouetteRenderer(walk.body, cam)
        masks = [r.render(p) for p in walk.poses]
        print(f'-- case {case}')
        paper = dict(key_frame_time_range_s=0.0, phase_search=0.0, position_search_m=0.0, tune_width=False)
        variants = [('keyframe', dict()), ('keyframe/no-footprints', dict()), ('keyframe/paper-only', paper),
                    ('keyframe/no-time-refine', dict(key_frame_time_range_s=0.0)),
                    ('keyframe/coordinate', dict(arm_search='coordinate')),
                    ('keyframe/grid', dict(arm_search='grid', arm_max_evals=49))]
        if args.per_frame:
            variants.append(('per_frame', dict(mode='per_frame')))
        for name, kw in variants:
            cfg = FitterConfig(footprint_foot_fraction=walk.body.heel_m / walk.body.foot_length_m, **kw)
            fitter = GaitFitter(cfg, cam)
            res, cpu = run(fitter, synthetic_inputs(walk, cam, masks, args.lag, 'no-footprints' not in name))
            ok = [x for x in res if x.fitted]
            P = np.array([x.pose for x in ok])
            G = walk.poses[[x.frame_index for x in ok]]
            e1 = np.sqrt(np.mean((P - G) ** 2, axis=0))
            e2 = np.sqrt(np.mean((mirrored(P) - G) ** 2, axis=0))
            err = e1 if e1[4:].sum() <= e2[4:].sum() else e2
            iou = np.mean([rqi(x.model_mask, masks[x.frame_index]) for x in ok])
            st = fitter.stats
            print(f'  {name:24s} cpu/frame {1e3 * cpu / len(res):7.1f} ms  IoU {iou:.3f}  fitted {len(ok)}/{len(res)}'
                  f'  factors knee/sh/el {fitter.factors[0]:.2f}/{fitter.factors[1]:.2f}/{fitter.factors[2]:.2f}')
            print(f'  {"":24s} RMSE torso xyz [m] {np.round(err[:3], 3)}  hips {np.round(err[4:6], 3)} knees '
                  f'{np.round(err[6:8], 3)} shoulders {np.round(err[8:10], 3)} elbows {np.round(err[10:12], 3)} [rad]')
            if name.startswith('keyframe'):
                kk = ', '.join(f'{k:.3f}({s[0]})' for _, k, s in fitter.key_frame_kappas())
                print(f'  {"":24s} evals: knee {st["knee_evals"]} arms {st["arm_evals"]} in {st["searches"]} '
                      f'searches, kappa {st["kappa_evals"]}, time {st["time_evals"]}, renders {st["renders"]}; '
                      f'kappas {kk}; height {fitter.person_height_m:.3f}')
            else:
                print(f'  {"":24s} evals {st["per_frame_evals"]} ({st["per_frame_evals"] / max(1, len(ok)):.0f}/frame)')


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
            res, cpu = run(fitter, inputs)
            ok = [x for x in res if x.fitted]
            iou = [rqi(x.model_mask, masks[x.frame_index]) for x in ok]
            print(f'  {vid.name} {mode:10s} frames {len(res)} fitted {len(ok)} key frames {kfs}  mean IoU '
                  f'{np.mean(iou) if iou else float("nan"):.3f}  cpu/frame {1e3 * cpu / len(res):.1f} ms  '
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
    args = ap.parse_args()
    if args.synthetic:
        report_synthetic(args)
    if args.casia:
        report_casia(args)


if __name__ == '__main__':
    main()
