#!/usr/bin/env python3
"""Fitting benchmark (issue #4 item 8): joint-angle RMSE, IoU and CPU per frame of three fitting rows side by side.

    make bench-fitting                    # = tools/in_env python -m gait_eval.bench_fitting
    python -m gait_eval.bench_fitting --quick    # smoke run, writes out/bench_fitting/ instead of docs/

Sequences with known joint angles, rendered by the project's superquadric body model (so the silhouette is
exact and the ground truth is the pose that drew it):

* DeepMimic (``../shared/data/deepmimic_walk``): the mocap limb angles drive our body
  (:func:`gait_sim.mocap.mocap_to_synthetic`, stance feet planted, key frames = the mocap's heel strikes,
  :func:`gait_sim.mocap.estimate_key_frames` ``'feet'``). The looping walk at its own speed and
  time-compressed (the same angles, faster cadence), two body sizes and both directions, and a segment of the
  long walk (real step-to-step variation). Skipped with a printed reason when the data is absent.
* the project's own model (:func:`gait_sim.synthesis.synthesize_walk`) at several cadences, heights, kappas
  and knee / shoulder / elbow factors.

Every sequence is fitted three times from the same inputs (the same masks, key frames at the nearest whole
frame, footprints at mid-stance, both confirmed ``--lag`` frames late as an online detector would):

* ``keyframe``: ``FitterConfig()`` (mode 'keyframe', the defaults, as the live node runs it: each frame
  released at once, searches within a per-step budget);
* ``offline``: ``FitterConfig(**OFFLINE_OVERRIDES)``, as ``process`` runs it (the whole sequence: frames held
  to the end, factors searched once over all of it, key instants refined);
* ``per_frame``: ``FitterConfig(mode='per_frame')`` (RQI maximised at every frame, no key frames);
* ``prior``: the untuned normative prior timed by the same key frames: kappa from the closed chain of the
  footprints (the paper's geometry; until a key frame's leading footprint is confirmed, the fitter's own
  silhouette fallback), knee / shoulder / elbow factors and body width left at 1
  (``tune_factors=False``, ``tune_width=False``), no key-instant refinement and no per-frame phase / position
  correction (``key_frame_time_range_s = phase_search = position_search_m = 0``).

Scores: RMSE per joint in degrees over the fitted frames, the worse of left and right (hip = max(l_p_hip,
r_p_hip), ...). Left/right: a lateral silhouette hardly tells the legs apart, so the fit is also scored with
its legs and arms swapped (:func:`mirrored`) and the better of the two is kept, once per sequence and row
(the whole sequence is swapped or not; a fitter that swaps the legs in the middle of a walk pays for it).
The per-frame best of the two is reported as well, for information. IoU = RQI of the full-resolution model
mask against the rendered silhouette, mean over the fitted frames. CPU: ``time.process_time()`` around every
``step()`` (and the final ``flush()``), per input frame; the ratio per_frame / keyframe is of this run only.
A fourth, fitter-free reference line gives the RMSE of the normative curves at the ground-truth phase
(kappa = factors = 1): what a perfectly timed, untuned prior would score.

CASIA-B (optional, ``--casia``): subject 001's six normal walks, masks by background subtraction against
the empty-room video, key frames from a stand-in detector (local maxima of the feet-region width), no
footprints; mean IoU only (no ground truth angles). Overlays of it go to ``out/bench_fitting/`` only (the
data must not be committed).

Outputs: ``docs/fitting.md`` (tables, machine, commit, command, verdict per target) and
``docs/bench/fitting_*.png`` (model outline and fill over a few frames of one DeepMimic-rendered and one
synthetic sequence, one strip per row). Nothing is asserted; the verdicts are printed and written.
"""

from __future__ import annotations

import argparse
import ast
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gait_common.camera import CameraModel
from gait_eval import sysinfo
from gait_eval.paths import data_root, workspace_root
from gait_fitter import fitting as _fitting
from gait_fitter.render import rqi
from gait_sim.synthesis import SyntheticWalk, synthesize_walk

ROOT = workspace_root()
#: Joints reported (name, index of the left column in JOINT_NAMES; the right one follows).
JOINTS = (('hip', 4), ('knee', 6), ('shoulder', 8), ('elbow', 10))
#: Targets of issue #4 item 8 (degrees; IoU on rendered data; CPU ratio per_frame / keyframe).
TARGETS = {'hip': 5.0, 'knee': 5.0, 'shoulder': 8.0, 'elbow': 8.0, 'iou': 0.75, 'casia_iou': 0.70, 'cpu_ratio': 5.0}
#: The untuned prior: no RQI search of any factor, no extension searches (kappa from the footprints).
PRIOR = dict(key_frame_time_range_s=0.0, phase_search=0.0, position_search_m=0.0, tune_width=False, tune_factors=False)
#: The three rows, in report order: (name, FitterConfig overrides).
ROWS = (('keyframe', {}), ('offline', _fitting.OFFLINE_OVERRIDES), ('per_frame', dict(mode='per_frame')),
        ('prior', PRIOR))
FPS = 25.0


# ------------------------------------------------------------------------------------------------------
# Sequences


@dataclass
class Sequence:
    """One rendered walk with ground truth."""

    name: str
    group: str  # 'deepmimic' or 'synthetic'
    description: str
    walk: SyntheticWalk
    camera: CameraModel
    masks: list = field(repr=False)
    fps: float = FPS  # stamps are frame_index / fps (a time-compressed mocap walk is played at FPS)

    @property
    def n_frames(self) -> int:
        return len(self.masks)

    @property
    def border_frames(self) -> int:
        """Frames whose silhouette touches the image border (partly out of view)."""
        return sum(1 for m in self.masks if m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())


def _render(walk: SyntheticWalk, cam: CameraModel) -> list:
    from gait_fitter.render import SilhouetteRenderer

    r = SilhouetteRenderer(walk.body, cam)
    return [r.render(p) for p in walk.poses]


def synthetic_cases(n_frames: int, quick: bool = False) -> list[tuple[str, str, dict]]:
    """(name, description, synthesize_walk kwargs) of the project-model walks."""
    cases = [
        ('syn_nominal', dict(cadence_steps_per_min=110, height_m=1.75, kappa=1.0, knee_scale=1.0, shoulder_scale=1.0,
                             elbow_scale=1.0, direction=1, start_phase=0.1, depth_y_m=6.0)),
        ('syn_fast_small', dict(cadence_steps_per_min=130, height_m=1.55, kappa=1.15, knee_scale=1.2,
                                shoulder_scale=1.5, elbow_scale=0.8, direction=1, start_phase=0.3, depth_y_m=7.0)),
        ('syn_slow_tall', dict(cadence_steps_per_min=90, height_m=1.90, kappa=0.9, knee_scale=0.85,
                               shoulder_scale=0.6, elbow_scale=1.3, direction=-1, start_phase=0.65, depth_y_m=6.0)),
        ('syn_mid', dict(cadence_steps_per_min=100, height_m=1.65, kappa=1.05, knee_scale=1.1, shoulder_scale=1.2,
                         elbow_scale=1.1, direction=-1, start_phase=0.85, depth_y_m=5.5)),
    ]
    if quick:
        cases = cases[:1]
    out = []
    for name, kw in cases:
        d = (f'cadence {kw["cadence_steps_per_min"]:g}/min, height {kw["height_m"]:.2f} m, kappa {kw["kappa"]:g}, '
             f'knee/shoulder/elbow x{kw["knee_scale"]:g}/{kw["shoulder_scale"]:g}/{kw["elbow_scale"]:g}, '
             f'{"right" if kw["direction"] == 1 else "left"}-going, depth {kw["depth_y_m"]:g} m')
        out.append((name, d, dict(kw, n_frames=n_frames, fps=FPS)))
    return out


def synthetic_sequences(cam: CameraModel, n_frames: int, quick: bool = False) -> list[Sequence]:
    seqs = []
    for name, desc, kw in synthetic_cases(n_frames, quick):
        walk = synthesize_walk(**kw)
        seqs.append(Sequence(name, 'synthetic', desc, walk, cam, _render(walk, cam)))
    return seqs


def deepmimic_sequences(data_dir: Path, cam: CameraModel, n_frames: int,
                        quick: bool = False) -> tuple[list[Sequence], str]:
    """DeepMimic-driven walks, or ``([], reason)`` when the data is absent / unreadable."""
    from gait_fitter.body import BodyShape
    from gait_sim.mocap import load_deepmimic, mocap_to_synthetic, resample, walk_from_frames

    data_dir = Path(data_dir)
    loop, long_walk = data_dir / 'humanoid3d_walk.txt', data_dir / 'humanoid3d_long_walk1.txt'
    if not loop.exists():
        return [], f'{loop} not found'
    try:
        base = load_deepmimic(loop, loop_cycles=6)
        long_w = load_deepmimic(long_walk) if long_walk.exists() and not quick else None
    except (OSError, ValueError) as e:
        return [], f'could not read the DeepMimic data in {data_dir}: {e}'
    cadence = 60.0 / (base.cycle_period_s / 2)
    # (name, source walk, time compression, start time (s), height, direction, depth)
    specs = [('dm_walk', base, 1.0, 0.0, 1.75, 1, 6.0, 'the looping walk at its own speed'),
             ('dm_walk_fast_small', base, 1.2, 0.3, 1.60, -1, 5.0, 'the looping walk time-compressed 1.2x')]
    if long_w is not None:
        specs.append(('dm_long_walk', long_w, 1.0, 11.2, 1.85, 1, 6.5,
                      'humanoid3d_long_walk1.txt from 11.2 s (its straightest 4 s; real step-to-step variation)'))
    if quick:
        specs = specs[:1]
    seqs = []
    for name, src, speed, t0, height, direction, depth, what in specs:
        # Sample at FPS / speed and play at FPS: the same angles at `speed` times the cadence.
        r = resample(src, FPS / speed)
        i0 = int(round(t0 * FPS / speed))
        if r.n_frames < i0 + n_frames:
            return [], f'{src.source} is too short for {n_frames} frames from {t0} s'
        sub = walk_from_frames(r.frames[i0:i0 + n_frames], r.skeleton, dt=speed / FPS,
                               heading=r.poses[i0:i0 + n_frames, 3], source=r.source)
        walk = mocap_to_synthetic(sub, body=BodyShape.from_height(height), direction=direction, depth_y_m=depth,
                                  key_method='feet', yaw='constant')
        cad = 60.0 * FPS / float(np.median(np.diff(walk.key_frame_indices))) if len(walk.key_frame_indices) > 1 \
            else cadence * speed
        desc = (f'{what}: ~{cad:.0f} steps/min, height {height:.2f} m, kappa {walk.scales["kappa"]:.2f} (mocap), '
                f'{"right" if direction == 1 else "left"}-going, depth {depth:g} m')
        seqs.append(Sequence(name, 'deepmimic', desc, walk, cam, _render(walk, cam)))
    return seqs, ''


# ------------------------------------------------------------------------------------------------------
# Fitting and scoring


def mirrored(pose):
    """The same pose with the legs / arms swapped (the lateral left-right ambiguity)."""
    p = np.array(pose, dtype=float, copy=True)
    for i in (4, 6, 8, 10):
        p[..., [i, i + 1]] = p[..., [i + 1, i]]
    return p


def fit_inputs(seq: Sequence, lag: int, mod=_fitting) -> list:
    """The FitInputs of a sequence: ground-truth key frames and mid-stance footprints, confirmed ``lag`` late."""
    walk, cam = seq.walk, seq.camera
    stamps = (np.arange(seq.n_frames) * (1e9 / seq.fps)).astype(np.int64)
    fps = []
    for f in walk.footprints:
        if f.first_frame < 0 or f.last_frame - f.first_frame < 4:
            continue
        peak = (f.first_frame + f.last_frame) // 2
        uv, _ = cam.project(np.r_[f.xy, 0.0])
        fps.append(mod.FootprintInfo(peak, int(stamps[peak]), (float(uv[0]), float(uv[1])), f.first_frame,
                                     f.last_frame, (float(f.xy[0]), float(f.xy[1]))))
    out = []
    for n in range(seq.n_frames):
        kfs = tuple(mod.KeyFrameInfo(int(k), int(stamps[k])) for k in walk.key_frame_indices if k <= n - lag)[-8:]
        fpi = tuple(f for f in fps if f.peak_frame_index <= n - lag)[-8:]
        out.append(mod.FitInput(n, int(stamps[n]), seq.masks[n], mod.CycleInfo(kfs, fpi, None)))
    return out


def run_timed(fitter, inputs):
    """Results, total CPU (s) and the CPU of the slowest single step() call (s; the final flush() excluded)."""
    res, worst, t_all = [], 0.0, time.process_time()
    for inp in inputs:
        t0 = time.process_time()
        res += fitter.step(inp)
        worst = max(worst, time.process_time() - t0)
    res += fitter.flush()
    return res, time.process_time() - t_all, worst


def joint_errors(P: np.ndarray, G: np.ndarray) -> dict:
    """Limb-angle errors of poses ``P`` against ground truth ``G`` ((N, 12), rad), l/r ambiguity resolved.

    Returns ``rmse`` ((8,) deg, JOINT_NAMES[4:] order, the sequence scored as fitted or swapped as a whole,
    whichever has the lower summed limb RMSE), ``swapped`` (bool) and ``rmse_framewise`` ((8,) deg, each
    frame scored as fitted or swapped, whichever is closer).
    """
    P, G = np.atleast_2d(P), np.atleast_2d(G)
    d1, d2 = (P - G)[:, 4:], (mirrored(P) - G)[:, 4:]
    e1, e2 = np.sqrt(np.mean(d1 ** 2, axis=0)), np.sqrt(np.mean(d2 ** 2, axis=0))
    swapped = bool(e2.sum() < e1.sum())
    pick = np.where((np.sum(d2 ** 2, axis=1) < np.sum(d1 ** 2, axis=1))[:, None], d2, d1)
    return {'rmse': np.degrees(e2 if swapped else e1), 'swapped': swapped,
            'rmse_framewise': np.degrees(np.sqrt(np.mean(pick ** 2, axis=0)))}


def per_joint(rmse8: np.ndarray) -> dict[str, float]:
    """{'hip': max(l, r), 'knee': ..., 'shoulder': ..., 'elbow': ...} of an (8,) RMSE (JOINT_NAMES[4:] order)."""
    return {name: float(max(rmse8[i - 4], rmse8[i - 3])) for name, i in JOINTS}


def fit_row(seq: Sequence, overrides: dict, lag: int, mod=_fitting) -> dict:
    """Fit one sequence with ``FitterConfig(**overrides)``; scores, CPU and the model masks."""
    body = seq.walk.body
    cfg = mod.FitterConfig(**dict(dict(footprint_foot_fraction=body.heel_m / body.foot_length_m), **overrides))
    fitter = mod.GaitFitter(cfg, seq.camera)
    inputs = fit_inputs(seq, lag, mod)
    res, cpu, worst = run_timed(fitter, inputs)
    res = sorted(res, key=lambda r: r.frame_index)
    ok = [r for r in res if r.fitted and r.pose is not None]
    row = {'frames': seq.n_frames, 'fitted': len(ok), 'cpu_ms': 1e3 * cpu / seq.n_frames, 'worst_step_ms': 1e3 * worst,
           'renders': int(getattr(fitter, 'stats', {}).get('renders', -1)),
           'factors': _factors(fitter),
           'reasons': sorted({r.reason for r in res if not r.fitted}),
           'masks': {r.frame_index: r.model_mask for r in ok if r.model_mask is not None}}
    if not ok:
        row.update(rmse=dict.fromkeys(('hip', 'knee', 'shoulder', 'elbow'), math.nan), iou=math.nan,
                   swapped=False, rmse_framewise={}, sq=np.full(8, math.nan), n_scored=0)
        return row
    idx = [r.frame_index for r in ok]
    P, G = np.array([r.pose for r in ok]), seq.walk.poses[idx]
    e = joint_errors(P, G)
    Pm = mirrored(P) if e['swapped'] else P
    row.update(rmse=per_joint(e['rmse']), rmse_framewise=per_joint(e['rmse_framewise']), swapped=e['swapped'],
               sq=np.sum(np.degrees(Pm - G)[:, 4:] ** 2, axis=0), n_scored=len(ok),
               iou=float(np.mean([rqi(r.model_mask, seq.masks[r.frame_index]) for r in ok])),
               ious={r.frame_index: rqi(r.model_mask, seq.masks[r.frame_index]) for r in ok})
    return row


def _factors(fitter) -> tuple[float, ...]:
    """(knee, shoulder, elbow, shoulder offset in degrees) of a fitter; () when it has none."""
    if not hasattr(fitter, 'factors'):
        return ()
    return tuple(float(v) for v in fitter.factors) + (math.degrees(getattr(fitter, 'shoulder_offset', 0.0)),)


def _factors_text(f: tuple[float, ...]) -> str:
    if len(f) < 3:
        return '-'
    return '/'.join(f'{v:.2f}' for v in f[:3]) + (f' ({f[3]:+.1f} deg)' if len(f) > 3 else '')


def oracle_prior(seq: Sequence) -> dict[str, float]:
    """RMSE (deg, per joint) of the normative curves at the ground-truth phase, kappa = factors = 1 (no fitting)."""
    A = seq.walk.motion.angles(seq.walk.phases)
    P = seq.walk.poses.copy()
    P[:, 4:] = A
    e = joint_errors(P, seq.walk.poses)['rmse']
    return dict(per_joint(e), sq=(e ** 2) * seq.walk.n_frames, n=seq.walk.n_frames)


def run_benchmark(seqs: list[Sequence], *, rows=ROWS, lag: int = 3, log=print, extra_mods: dict | None = None) -> dict:
    """Fit every sequence with every row. Returns ``{'sequences': [...], 'summary': {...}}``.

    Each sequence entry: ``name, group, description, frames, border_frames, oracle`` (per-joint RMSE of the
    perfectly timed prior) and ``rows`` ({row name: fit_row() dict}). ``summary``: {group: {row: pooled
    figures}} for the groups 'deepmimic', 'synthetic' and 'all' (RMSE pooled over the frames, IoU mean of the
    sequence means, CPU total / frames, ``cpu_ratio`` = that row's CPU per frame / keyframe's).
    """
    out = []
    for seq in seqs:
        log(f'-- {seq.name} ({seq.group}, {seq.n_frames} frames, {seq.border_frames} touching the border): '
            f'{seq.description}')
        entry = {'name': seq.name, 'group': seq.group, 'description': seq.description, 'frames': seq.n_frames,
                 'border_frames': seq.border_frames, 'oracle': oracle_prior(seq), 'rows': {}}
        for name, kw in rows:
            mod = (extra_mods or {}).get(name, _fitting)
            r = fit_row(seq, kw, lag, mod)
            entry['rows'][name] = r
            log(f'  {name:12s} ' + row_text(r, entry['rows'].get('keyframe')))
        o = entry['oracle']
        log(f'  {"(oracle prior)":12s} hip {o["hip"]:4.1f} knee {o["knee"]:4.1f} shoulder {o["shoulder"]:4.1f} '
            f'elbow {o["elbow"]:4.1f} deg (normative curves at the true phase, no fitting)')
        out.append(entry)
    return {'sequences': out, 'summary': summarise(out, [n for n, _ in rows])}


def row_text(r: dict, ref: dict | None) -> str:
    rm = r['rmse']
    ratio = f'  x{r["cpu_ms"] / ref["cpu_ms"]:.2f} keyframe CPU' if ref is not None and ref is not r else ''
    return (f'hip {rm["hip"]:4.1f} knee {rm["knee"]:4.1f} shoulder {rm["shoulder"]:4.1f} elbow {rm["elbow"]:4.1f} deg'
            f'{" (l/r swapped)" if r["swapped"] else ""}  IoU {r["iou"]:.3f}  cpu {r["cpu_ms"]:6.1f} ms/frame '
            f'(worst step {r["worst_step_ms"]:4.0f} ms){ratio}  fitted {r["fitted"]}/{r["frames"]}')


def summarise(entries: list[dict], row_names: list[str]) -> dict:
    summary = {}
    for group in ('deepmimic', 'synthetic', 'all'):
        es = [e for e in entries if group in ('all', e['group'])]
        if not es:
            continue
        g = {}
        for name in row_names:
            rs = [e['rows'][name] for e in es]
            n = sum(r['n_scored'] for r in rs)
            sq = np.sum([r['sq'] for r in rs if r['n_scored']], axis=0) if n else np.full(8, math.nan)
            rmse = per_joint(np.sqrt(sq / n)) if n else dict.fromkeys(('hip', 'knee', 'shoulder', 'elbow'), math.nan)
            frames = sum(r['frames'] for r in rs)
            g[name] = {'rmse': rmse, 'iou': float(np.mean([r['iou'] for r in rs])),
                       'cpu_ms': float(sum(r['cpu_ms'] * r['frames'] for r in rs) / frames),
                       'fitted': sum(r['fitted'] for r in rs), 'frames': frames, 'sequences': len(rs),
                       'swapped': sum(r['swapped'] for r in rs)}
        ref = g.get('keyframe')
        for v in g.values():
            v['cpu_ratio'] = v['cpu_ms'] / ref['cpu_ms'] if ref else math.nan
        n = sum(e['oracle']['n'] for e in es)
        g['oracle prior'] = {'rmse': per_joint(np.sqrt(np.sum([e['oracle']['sq'] for e in es], axis=0) / n)),
                             'iou': math.nan, 'cpu_ms': math.nan, 'cpu_ratio': math.nan, 'fitted': 0, 'frames': n,
                             'sequences': len(es), 'swapped': 0}
        summary[group] = g
    return summary


def reading(summary: dict) -> list[str]:
    """Generated notes: how much of the keyframe row's error the perfectly timed prior already has, etc."""
    L = ['### Reading the figures', '']
    for group in ('deepmimic', 'synthetic'):
        g = summary.get(group)
        if not g or 'keyframe' not in g:
            continue
        k, o = g['keyframe'], g['oracle prior']
        miss = [j for j in ('hip', 'knee', 'shoulder', 'elbow') if k['rmse'][j] > TARGETS[j]]
        label = 'DeepMimic-rendered' if group == 'deepmimic' else 'synthetic'
        if miss:
            parts = [f'{j} {k["rmse"][j]:.1f} deg (oracle prior {o["rmse"][j]:.1f}: '
                     + ('the perfectly timed untuned curve is over the target already: the fit has to correct the '
                        'curve\'s shape, with factors about zero and, for the shoulder, an offset)'
                        if o['rmse'][j] > TARGETS[j] else
                        'within the target, so the miss is the fit\'s)') for j in miss]
            L.append(f'- {label}: keyframe misses {"; ".join(parts)}.')
        else:
            L.append(f'- {label}: keyframe meets every joint target.')
        if 'prior' in g:
            p = g['prior']
            L.append(f'- {label}: tuning vs the untuned prior: hip {p["rmse"]["hip"]:.1f} -> {k["rmse"]["hip"]:.1f}, '
                     f'knee {p["rmse"]["knee"]:.1f} -> {k["rmse"]["knee"]:.1f}, shoulder {p["rmse"]["shoulder"]:.1f} -> '
                     f'{k["rmse"]["shoulder"]:.1f}, elbow {p["rmse"]["elbow"]:.1f} -> {k["rmse"]["elbow"]:.1f} deg, IoU '
                     f'{p["iou"]:.3f} -> {k["iou"]:.3f}, for {k["cpu_ms"] / p["cpu_ms"]:.1f}x its CPU.')
        if 'per_frame' in g:
            p = g['per_frame']
            L.append(f'- {label}: per_frame: IoU {p["iou"]:.3f} (keyframe {k["iou"]:.3f}) with joint RMSE '
                     f'{min(p["rmse"].values()):.0f}-{max(p["rmse"].values()):.0f} deg.')
    L.append('')
    return L


def verdicts(summary: dict, casia: dict | None = None) -> list[tuple[str, str, str]]:
    """(target, measured, verdict) lines for the keyframe row (pooled over each group of rendered sequences)."""
    out = []
    for group, row in [(g, r) for g in ('deepmimic', 'synthetic', 'all') for r in ('keyframe', 'offline')]:
        g = summary.get(group)
        if not g or row not in g:
            continue
        k = g[row]
        label = {'deepmimic': 'DeepMimic-rendered', 'synthetic': 'synthetic', 'all': 'all rendered'}[group]
        label = f'{row} row, {label}'
        for j in ('hip', 'knee', 'shoulder', 'elbow'):
            v = k['rmse'][j]
            out.append((f'{j} RMSE <= {TARGETS[j]:g} deg ({label})', f'{v:.1f} deg',
                        'holds' if v <= TARGETS[j] else f'misses by {v - TARGETS[j]:.1f} deg'))
        out.append((f'mean IoU >= {TARGETS["iou"]:.2f} ({label})', f'{k["iou"]:.3f}',
                    'holds' if k['iou'] >= TARGETS['iou'] else f'misses by {TARGETS["iou"] - k["iou"]:.3f}'))
        if 'per_frame' in g:
            p = g['per_frame']
            ratio = p['cpu_ms'] / k['cpu_ms']
            worse = [j for j in ('hip', 'knee', 'shoulder', 'elbow') if k['rmse'][j] > p['rmse'][j]]
            out.append((f'CPU <= per_frame / {TARGETS["cpu_ratio"]:g} ({label}, this run)',
                        f'per_frame / {row} = {ratio:.2f}',
                        'holds' if ratio >= TARGETS['cpu_ratio'] else f'misses ({ratio:.2f}x < {TARGETS["cpu_ratio"]:g}x)'))
            out.append((f'RMSE <= per_frame RMSE, every joint ({label})',
                        ', '.join(f'{j} {k["rmse"][j]:.1f}/{p["rmse"][j]:.1f}' for j in ('hip', 'knee', 'shoulder',
                                                                                          'elbow')),
                        'holds' if not worse else f'misses ({", ".join(worse)} worse)'))
        if 'prior' in g:
            p = g['prior']
            better = [j for j in ('hip', 'knee') if k['rmse'][j] < p['rmse'][j]]
            out.append((f'tuning beats the untuned prior, hip and knee ({label}; issue #4, not a numeric target)',
                        ', '.join(f'{j} {k["rmse"][j]:.1f}/{p["rmse"][j]:.1f}' for j in ('hip', 'knee')) +
                        f'; IoU {k["iou"]:.3f}/{p["iou"]:.3f}',
                        'holds' if len(better) == 2 else
                        (f'partly ({", ".join(better)} better)' if better else 'misses (not better)')))
    if casia and casia.get('walks'):
        for row in ('keyframe', 'offline'):
            if row not in casia['walks'][0]['rows']:
                continue
            v = float(np.mean([w['rows'][row]['iou'] for w in casia['walks']]))
            out.append((f'mean IoU >= {TARGETS["casia_iou"]:.2f} on the CASIA 001 walks ({row} row; stand-in key '
                        'frames, no footprints: the pipeline\'s own figure is in docs/keyframes.md)', f'{v:.3f}',
                        'holds' if v >= TARGETS['casia_iou'] else f'misses by {TARGETS["casia_iou"] - v:.3f}'))
    return out


# ------------------------------------------------------------------------------------------------------
# Overlays (cv2 only)


def overlay_strip(seq: Sequence, entry: dict, frames: list[int], path: Path, *, rows=('keyframe', 'per_frame', 'prior'),
                  scale: int = 2, images: list | None = None) -> None:
    """Model fill (translucent) and outline over ``frames`` of the rendered colour video, one strip per row."""
    import cv2

    from gait_sim.synthesis import render_frames

    if images is None:
        want = set(frames)
        images = {}
        for i, (img, _) in enumerate(render_frames(seq.walk, seq.camera, textured=True)):
            if i in want:
                images[i] = img
            if i >= max(frames):
                break
    else:
        images = dict(zip(frames, images, strict=True))
    # Crop: the union of every silhouette and model mask shown, padded.
    union = np.zeros(seq.masks[0].shape, bool)
    for i in frames:
        union |= seq.masks[i]
        for r in rows:
            m = entry['rows'].get(r, {}).get('masks', {}).get(i)
            if m is not None:
                union |= m
    ys, xs = np.nonzero(union)
    H, W = union.shape
    y0, y1 = max(0, ys.min() - 12), min(H, ys.max() + 13)
    colours = {'keyframe': (60, 220, 60), 'per_frame': (40, 160, 255), 'prior': (255, 120, 200)}
    strips = []
    for r in rows:
        if r not in entry['rows']:
            continue
        tiles = []
        for i in frames:
            img = images[i].copy()
            m = entry['rows'][r]['masks'].get(i)
            col = colours.get(r, (0, 255, 255))
            if m is not None:
                fill = img.copy()
                fill[m] = col
                img = cv2.addWeighted(fill, 0.35, img, 0.65, 0)
                cs, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
                cv2.drawContours(img, cs, -1, col, 1, lineType=cv2.LINE_8)
            ms = seq.masks[i]
            cx = int(np.mean(np.nonzero(ms)[1])) if ms.any() else W // 2
            half = max(60, (y1 - y0) // 2)
            x0 = int(np.clip(cx - half, 0, max(0, W - 2 * half)))
            tile = img[y0:y1, x0:x0 + 2 * half]
            tile = cv2.resize(tile, (tile.shape[1] * scale, tile.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
            iou = entry['rows'][r].get('ious', {}).get(i, math.nan)
            label = f'{r} f{i} IoU {iou:.2f}'
            (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
            cv2.rectangle(tile, (0, 0), (tw + 6, th + 8), (255, 255, 255), -1)
            cv2.putText(tile, label, (3, th + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
            tiles.append(tile)
        h = max(t.shape[0] for t in tiles)
        tiles = [cv2.copyMakeBorder(t, 0, h - t.shape[0], 0, 2, cv2.BORDER_CONSTANT, value=(255, 255, 255))
                 for t in tiles]
        strips.append(np.hstack(tiles))
    w = max(s.shape[1] for s in strips)
    strips = [cv2.copyMakeBorder(s, 0, 2, 0, w - s.shape[1], cv2.BORDER_CONSTANT, value=(255, 255, 255)) for s in strips]
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.vstack(strips))


def overlay_frames(entry: dict, n: int = 5) -> list[int]:
    """``n`` frames spread over the second half of the walk (after the first key frames), where all rows fit."""
    common = None
    for r in entry['rows'].values():
        s = set(r['masks'])
        common = s if common is None else common & s
    idx = sorted(common or [])
    if not idx:
        return []
    lo = idx[len(idx) // 3]
    sel = np.linspace(lo, idx[-1], n).round().astype(int)
    return sorted({min(idx, key=lambda k, s=s: abs(k - s)) for s in sel})


# ------------------------------------------------------------------------------------------------------
# CASIA-B (optional, real silhouettes, IoU only)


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
    masks, images = [], []
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    while True:
        ok, f = cap.read()
        if not ok:
            break
        images.append(f)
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
    return masks, images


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


def run_casia(casia_dir: Path, *, lag: int, rows=ROWS, quick: bool = False, log=print,
              overlay_dir: Path | None = None) -> dict:
    """Fit subject 001's normal walks; ``{'walks': [...]}`` or ``{'skipped': reason}``."""
    d = Path(casia_dir)
    bk = d / '001-bkgrd-090.avi'
    if not bk.exists():
        return {'skipped': f'{bk} not found'}
    vids = sorted(d.glob('001-nm-0*-090.avi'))[:1 if quick else None]
    if not vids:
        return {'skipped': f'no 001-nm-0*-090.avi in {d}'}
    log('== CASIA-B 001, 90 deg: masks by background subtraction, stand-in key frames, no footprints')
    walks = []
    for vid in vids:
        masks, images = casia_masks(vid, bk)
        kfs = feet_width_key_frames(masks)
        stamps = [int(i * 40e6) for i in range(len(masks))]
        inputs = []
        for n, m in enumerate(masks):
            kk = tuple(_fitting.KeyFrameInfo(k, stamps[k]) for k in kfs if k <= n - lag)[-8:]
            # the key-frame stage reports the half period once it has seen two valleys
            hp = (kk[-1].stamp_ns - kk[0].stamp_ns) * 1e-9 / (len(kk) - 1) if len(kk) >= 2 else None
            inputs.append(_fitting.FitInput(n, stamps[n], m, _fitting.CycleInfo(kk, (), hp)))
        w = {'name': vid.stem, 'frames': len(masks), 'key_frames': kfs, 'rows': {}}
        for name, kw in rows:
            fitter = _fitting.GaitFitter(_fitting.FitterConfig(**dict(dict(min_person_px=300), **kw)))
            res, cpu, worst = run_timed(fitter, inputs)
            ok = [x for x in res if x.fitted]
            ious = {x.frame_index: rqi(x.model_mask, masks[x.frame_index]) for x in ok}
            w['rows'][name] = {'iou': float(np.mean(list(ious.values()))) if ious else math.nan, 'ious': ious,
                               'fitted': len(ok), 'frames': len(masks), 'cpu_ms': 1e3 * cpu / len(masks),
                               'worst_step_ms': 1e3 * worst, 'height_m': float(fitter.person_height_m),
                               'factors': _factors(fitter),
                               'masks': {x.frame_index: x.model_mask for x in ok}}
            r = w['rows'][name]
            log(f'  {vid.stem} {name:10s} fitted {len(ok)}/{len(masks)}  mean IoU {r["iou"]:.3f}  cpu '
                f'{r["cpu_ms"]:.1f} ms/frame (worst step {r["worst_step_ms"]:.0f} ms)  height {r["height_m"]:.2f} m  '
                f'factors {np.round(r["factors"], 2)}')
        if overlay_dir is not None and vid == vids[0]:
            fr = overlay_frames(w, 5)
            if fr:
                pseudo = Sequence(vid.stem, 'casia', '', None, None, masks)  # type: ignore[arg-type]
                overlay_strip(pseudo, w, fr, overlay_dir / f'fitting_casia_{vid.stem}.png',
                              images=[images[i] for i in fr])
        for r in w['rows'].values():
            r.pop('masks')
        walks.append(w)
    return {'walks': walks}


# ------------------------------------------------------------------------------------------------------
# Report


def _git(*args: str) -> str:
    return sysinfo.git(ROOT, *args)


def machine_info() -> dict:
    import cv2

    cpu = sysinfo.cpu_model() or platform.processor() or 'unknown'
    load = sysinfo.loadavg()
    commit = _git('rev-parse', '--short=12', 'HEAD') or 'unknown'
    dirty = [ln.split(maxsplit=1)[-1] for ln in _git('status', '--porcelain', '--untracked-files=no', '--',
                                                     'src/gait_fitter/gait_fitter', 'src/gait_common').splitlines()]
    return {'date': time.strftime('%Y-%m-%d %H:%M:%S %Z'), 'cpu': cpu, 'cores': os.cpu_count(),
            'platform': platform.platform(), 'python': platform.python_version(), 'numpy': np.__version__,
            'cv2': cv2.__version__, 'commit': commit, 'dirty': dirty, 'loadavg': load}


def _f(v: float, fmt: str = '.1f') -> str:
    return 'n/a' if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def write_markdown(report: dict, path: Path, *, machine: dict, command: str, args_text: str,
                   overlays: list[tuple[str, str]], casia: dict | None, skipped: list[str], wall_s: float) -> str:
    L = ['# Fitting benchmark', '',
         'Written by `make bench-fitting` (`python -m gait_eval.bench_fitting`; the method is in its docstring).',
         'Issue #4 item 8: joint-angle RMSE, IoU and CPU per frame of key-frame tuning, per-frame mode and the',
         'untuned normative prior, side by side on the same sequences in one run. Figures are of one run on a',
         'shared machine; nothing here is asserted by a test.', '',
         f'- Command: `{command}` ({args_text})',
         f'- Commit: `{machine["commit"]}`' + (f', with uncommitted changes in {", ".join(f"`{d}`" for d in machine["dirty"])}'
                                               if machine['dirty'] else ' (fitter sources clean)'),
         f'- Machine: {machine["cpu"]}, {machine["cores"]} cores, {machine["platform"]}; Python {machine["python"]}, '
         f'numpy {machine["numpy"]}, OpenCV {machine["cv2"]}',
         f'- Date: {machine["date"]}; load average at the start {machine["loadavg"]}, at the end '
         f'{machine.get("loadavg_end", "n/a")}; wall time {wall_s:.0f} s', '']
    for s in skipped:
        L.append(f'- **Skipped**: {s}')
    if skipped:
        L.append('')
    L += ['## How it is measured', '',
          '- Rows (same inputs for all four): **keyframe** = `FitterConfig()` (the defaults, mode `keyframe`, as the '
          'live node runs it); **offline** = `FitterConfig(**OFFLINE_OVERRIDES)`, as `process` runs it (whole '
          'sequence: frames held to the end, factors searched once, key instants refined); '
          '**per_frame** = `FitterConfig(mode=\'per_frame\')`; **prior** = the untuned normative prior timed by the '
          'same key frames: `tune_factors=False, tune_width=False, key_frame_time_range_s=0, phase_search=0, '
          'position_search_m=0` (kappa still from the footprints\' closed chain -- until a key frame\'s leading footprint '
          'is confirmed, about a quarter cycle later, from the fitter\'s silhouette fallback; no factor search).',
          '- Inputs: silhouettes rendered by the project\'s body model with the ground-truth poses (320x240 default '
          'camera, 25 fps); key frames at the nearest whole frame (DeepMimic: its heel strikes), footprints at '
          'mid-stance, both confirmed 3 frames late (online).',
          '- RMSE: degrees over the fitted frames, the worse of left and right. Left/right: each sequence and row '
          'is scored as fitted and with legs and arms swapped, and the better is kept for the whole sequence '
          '("swapped" counts how often the swapped one won). "Per-frame l/r" is the RMSE when each frame may pick '
          'its better side (information only; it forgives mid-walk swaps).',
          '- IoU: RQI of the full-resolution model mask against the silhouette, mean over fitted frames (mean of the '
          'sequence means). CPU: `time.process_time()` around every `step()` and the final `flush()`, per input '
          'frame. Ratio: row CPU / keyframe CPU, this run.',
          '- Oracle prior (no fitter): the normative curves at the ground-truth phase with kappa = factors = 1.', '']
    L += ['## Targets (keyframe and offline rows)', '', '| target | measured | verdict |', '|---|---|---|']
    for t, m, v in verdicts(report['summary'], casia):
        L.append(f'| {t} | {m} | {v} |')
    L += ['', '## Summary (pooled over the sequences of each group)', '',
          '| group | row | hip | knee | shoulder | elbow | IoU | CPU ms/frame | CPU / keyframe | fitted | swapped |',
          '|---|---|---|---|---|---|---|---|---|---|---|']
    for group, g in report['summary'].items():
        for name, v in g.items():
            rm = v['rmse']
            oracle = name == 'oracle prior'
            L.append(f'| {group} | {name} | {_f(rm["hip"])} | {_f(rm["knee"])} | {_f(rm["shoulder"])} | '
                     f'{_f(rm["elbow"])} | {_f(v["iou"], ".3f")} | {_f(v["cpu_ms"])} | {_f(v["cpu_ratio"], ".2f")} | '
                     + ('(no fitting) | |' if oracle else f'{v["fitted"]}/{v["frames"]} | {v["swapped"]}/{v["sequences"]} |'))
    L += ['', 'RMSE in degrees (max of left/right).', '']
    L += reading(report['summary'])
    L += ['## Per sequence', '',
          '| sequence | row | hip | knee | shoulder | elbow | per-frame l/r hip/knee | IoU | CPU ms/frame '
          '| worst step ms | CPU / keyframe | fitted | factors knee/shoulder/elbow (shoulder offset) |',
          '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for e in report['sequences']:
        ref = e['rows'].get('keyframe')
        for name, r in e['rows'].items():
            rm, fw = r['rmse'], r.get('rmse_framewise') or {}
            fac = _factors_text(r['factors']) if name != 'per_frame' else '-'
            L.append(f'| {e["name"]} | {name} | {_f(rm["hip"])} | {_f(rm["knee"])} | {_f(rm["shoulder"])} | '
                     f'{_f(rm["elbow"])}{" (swapped)" if r["swapped"] else ""} | '
                     f'{_f(fw.get("hip", math.nan))}/{_f(fw.get("knee", math.nan))} | {_f(r["iou"], ".3f")} | '
                     f'{_f(r["cpu_ms"])} | {_f(r["worst_step_ms"], ".0f")} | '
                     f'{_f(r["cpu_ms"] / ref["cpu_ms"], ".2f") if ref else "n/a"} | {r["fitted"]}/{r["frames"]} | '
                     f'{fac} |')
        o = e['oracle']
        L.append(f'| {e["name"]} | oracle prior | {_f(o["hip"])} | {_f(o["knee"])} | {_f(o["shoulder"])} | '
                 f'{_f(o["elbow"])} | | | | | | | |')
    L += ['', '| sequence | group | frames (touching the border) | what |', '|---|---|---|---|']
    for e in report['sequences']:
        L.append(f'| {e["name"]} | {e["group"]} | {e["frames"]} ({e["border_frames"]}) | {e["description"]} |')
    L.append('')
    if casia is not None:
        L += ['## CASIA-B 001 (real silhouettes, IoU only)', '']
        if casia.get('skipped'):
            L += [f'Skipped: {casia["skipped"]}.', '']
        else:
            L += ['Masks by background subtraction against the empty-room video; key frames from the stand-in '
                  'feet-width detector; no footprints (so the prior row\'s kappa comes from the silhouette fit). '
                  'Overlays are written to `out/bench_fitting/` only (the data must not be committed).', '',
                  '| walk | row | fitted | mean IoU | CPU ms/frame | CPU / keyframe | height m | factors |',
                  '|---|---|---|---|---|---|---|---|']
            for w in casia['walks']:
                ref = w['rows'].get('keyframe')
                for name, r in w['rows'].items():
                    fac = _factors_text(r['factors']) if name != 'per_frame' else '-'
                    L.append(f'| {w["name"]} | {name} | {r["fitted"]}/{r["frames"]} | {_f(r["iou"], ".3f")} | '
                             f'{_f(r["cpu_ms"])} | {_f(r["cpu_ms"] / ref["cpu_ms"], ".2f") if ref else "n/a"} | '
                             f'{r["height_m"]:.2f} | {fac} |')
            for name in casia['walks'][0]['rows']:
                v = [w['rows'][name]['iou'] for w in casia['walks']]
                L.append(f'| mean | {name} | | {_f(float(np.mean(v)), ".3f")} | | | | |')
            L.append('')
    if overlays:
        L += ['## Overlays', '',
              'Model fill (translucent) and outline over the rendered colour frames, one strip per row '
              '(green keyframe, orange per_frame, pink prior); labels give the frame and its IoU.', '']
        for title, rel in overlays:
            L += [f'{title}:', '', f'![{title}]({rel})', '']
    text = '\n'.join(L)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


# ------------------------------------------------------------------------------------------------------


def parse_variant(v: str) -> tuple[str, dict]:
    """``'name:field=value;field=value'`` -> (name, FitterConfig overrides)."""
    name, _, kv = v.partition(':')
    kw = {}
    for item in filter(None, kv.split(';')):
        k, _, val = item.partition('=')
        kw[k.strip()] = ast.literal_eval(val.strip())
    return name, kw


def load_fitting(path: str):
    """A fitting module from a file (e.g. an older fitting.py: ``git show HEAD~1:.../fitting.py > /tmp/f.py``)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location('fitting_compare', path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules['fitting_compare'] = mod
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--quick', action='store_true',
                    help='smoke run: 40 frames, one DeepMimic and one synthetic walk, one CASIA walk; writes to '
                         'out/bench_fitting/ unless --out is given')
    ap.add_argument('--frames', type=int, default=None, help='frames per rendered sequence (default 80, quick 40)')
    ap.add_argument('--width', type=int, default=320)
    ap.add_argument('--height', type=int, default=240)
    ap.add_argument('--lag', type=int, default=3, help='key frames / footprints are confirmed this many frames late')
    ap.add_argument('--data', default=None, help='real walking data, read only (default: $GAIT_DATA, else ../shared/data)')
    ap.add_argument('--deepmimic', default=None, help="DeepMimic walk folder (default DATA/deepmimic_walk; '' = skip)")
    ap.add_argument('--casia', default=None, help="CASIA-B 090 folder (default DATA/casia_b_090; '' = skip)")
    ap.add_argument('--no-synthetic', dest='synthetic', action='store_false')
    ap.add_argument('--only', default='', help='run only the sequences whose name contains this')
    ap.add_argument('--out', default=None, help='report folder (default docs/, quick: out/bench_fitting/)')
    ap.add_argument('--compare', default='', help="also run keyframe mode of this fitting.py (row 'keyframe[compare]')")
    ap.add_argument('--variant', action='append', default=[],
                    help="extra row 'name:field=value;field=value' (FitterConfig overrides, repeatable)")
    args = ap.parse_args(argv)
    data = data_root(args.data)
    if args.deepmimic is None:
        args.deepmimic = str(data / 'deepmimic_walk')
    if args.casia is None:
        args.casia = str(data / 'casia_b_090')
    t_wall = time.time()
    frames = args.frames or (40 if args.quick else 80)
    out = Path(args.out) if args.out else (ROOT / 'out' / 'bench_fitting' if args.quick else ROOT / 'docs')
    side_dir = ROOT / 'out' / 'bench_fitting'
    machine = machine_info()
    cam = CameraModel.default(args.width, args.height)
    rows = list(ROWS)
    mods = {}
    if args.compare:
        rows.append(('keyframe[compare]', {}))
        mods['keyframe[compare]'] = load_fitting(args.compare)
    rows += [parse_variant(v) for v in args.variant]
    print(f'== fitting benchmark: {args.width}x{args.height} at {FPS:g} fps, {frames} frames per sequence, lag '
          f'{args.lag}; commit {machine["commit"]}; RMSE [deg] = max of l/r')
    seqs, skipped = [], []
    if args.deepmimic:
        dm, why = deepmimic_sequences(Path(args.deepmimic), cam, frames, args.quick)
        if why:
            skipped.append(f'DeepMimic sequences: {why}')
            print(f'== DeepMimic: skipped ({why})')
        seqs += dm
    else:
        skipped.append('DeepMimic sequences: --deepmimic not given')
    if args.synthetic:
        seqs += synthetic_sequences(cam, frames, args.quick)
    if args.only:
        seqs = [s for s in seqs if args.only in s.name]
    if not seqs:
        print('no sequences to run')
        return 1
    report = run_benchmark(seqs, rows=rows, lag=args.lag, extra_mods=mods)
    casia = None
    if args.casia:
        casia = run_casia(Path(args.casia), lag=args.lag, rows=rows[:3], quick=args.quick, overlay_dir=side_dir)
        if casia.get('skipped'):
            print(f'== CASIA: skipped ({casia["skipped"]})')
    # Overlays: the first DeepMimic and the first synthetic sequence.
    img_dir = out / 'bench'
    overlays = []
    for group in ('deepmimic', 'synthetic'):
        k = next((i for i, s in enumerate(seqs) if s.group == group), None)
        if k is None:
            continue
        seq, entry = seqs[k], report['sequences'][k]
        fr = overlay_frames(entry, 5)
        if fr:
            p = img_dir / f'fitting_{seq.name}.png'
            overlay_strip(seq, entry, fr, p, rows=[n for n, _ in ROWS])
            overlays.append((f'{seq.name} ({seq.description})', os.path.relpath(p, out)))
            print(f'overlay: {p}')
    print('== summary (pooled; RMSE deg max of l/r)')
    for group, g in report['summary'].items():
        for name, v in g.items():
            rm = v['rmse']
            if name == 'oracle prior':
                print(f'  {group:9s} {name:14s} hip {rm["hip"]:4.1f} knee {rm["knee"]:4.1f} shoulder '
                      f'{rm["shoulder"]:4.1f} elbow {rm["elbow"]:4.1f}  (no fitting)')
                continue
            print(f'  {group:9s} {name:14s} hip {rm["hip"]:4.1f} knee {rm["knee"]:4.1f} shoulder {rm["shoulder"]:4.1f} '
                  f'elbow {rm["elbow"]:4.1f}  IoU {v["iou"]:.3f}  cpu {v["cpu_ms"]:6.1f} ms/frame  x{v["cpu_ratio"]:.2f} '
                  f'keyframe  fitted {v["fitted"]}/{v["frames"]}')
    print('== targets (keyframe row)')
    for t, m, v in verdicts(report['summary'], casia):
        print(f'  {t}: {m} -> {v}')
    machine['loadavg_end'] = machine_info()['loadavg']
    cmd = 'make bench-fitting' if not argv and len(sys.argv) == 1 else \
        'python -m gait_eval.bench_fitting ' + ' '.join(argv if argv is not None else sys.argv[1:])
    args_text = (f'{frames} frames per sequence, {args.width}x{args.height}, lag {args.lag}'
                 + (', quick' if args.quick else ''))
    md = out / 'fitting.md'
    write_markdown(report, md, machine=machine, command=cmd, args_text=args_text, overlays=overlays, casia=casia,
                   skipped=skipped + ([f'CASIA-B: {casia["skipped"]}'] if casia and casia.get('skipped') else []),
                   wall_s=time.time() - t_wall)
    print(f'wrote {md} ({time.time() - t_wall:.0f} s wall)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
