#!/usr/bin/env python3
"""Fitting accuracy against ground truth the fitter's own model did not make: `make bench-fitting` -> docs/fitting.md.

    make bench-fitting                                   # = tools/in_env python -m gait_eval.bench_fitting
    python -m gait_eval.bench_fitting --quick            # mocap renders only, no per-frame row -> out/bench_fitting/
    python -m gait_eval.bench_fitting --only cmu,tired   # sequences whose name contains one of these

Every sequence goes the way a user's footage goes: a folder of frames and masks, ``import`` (the project's
own, in-process: :func:`gait_bringup.import_footage.import_footage`) into an input bag, then ``process``
(:func:`gait_bringup.process.process_bag`) once per row, and the output bag is scored
(:mod:`gait_eval.fit_score`). Rows, side by side in one run:

- ``prior_true``: the normative curves (every factor 1, offset 0) at the phase of the true key frames, no
  fitting, no image: what the unscaled prior scores when its timing is perfect;
- ``prior_contact``: the same with the phase from the true initial contacts (the first frame of each
  double-support interval, where the truth has it): the normative curves' phase 0 is the initial contact, a
  frame or two before the key frame (maximal ankle separation), and the prior is sensitive to that shift;
- ``bound``: the motion model's per-joint scale and offset and one phase shift fitted by least squares to the
  truth itself (:func:`gait_eval.fit_score.model_bound`): not a method but the limit of the model class, what a
  fitter with this motion model could at best score; the gap between it and a tuned row is estimation error;
- ``prior``: ``process --prior-only``: the same pipeline with every factor and offset held at its prior
  (the fitter's own key frames, phase and placement);
- ``offline``: ``process`` (the defaults: whole sequence, factors searched once);
- ``live``: ``process --online`` (exactly as the live node fits);
- ``per_frame``: ``process --params`` with the fitter's ``mode: per_frame`` (a pose search at every frame).

Sequences:

- ``mocap``: every folder of ``DATA/mocap_renders`` (real mocap walks of other people, drawn by a renderer
  that is not the project's; the headline table);
- ``deepmimic``: DeepMimic walks (``DATA/deepmimic_walk``) drawn by :mod:`gait_sim.capsule_render` with
  bodies that are not the fitter's (own girths and segment proportions, jacket / coat, trousers);
- ``synthetic``: the fitter's own synthesis (its body and motion model) -- a regression row only, never
  evidence of accuracy on people;
- ``casia`` / ``davis``: CASIA-B subject 001 (masks by the project's segmenter) and DAVIS lucia (hand masks),
  key-frame labels in ``docs/labels``: IoU and key-frame F1 only (no angle truth).

Scores per sequence and row: joint RMSE (deg; per joint, hip+knee, shoulder+elbow; left/right resolved once
per sequence), IoU of the model mask against the input mask, key-frame F1 (+-2 frames, don't-cares neutral),
footprints found, the factors from ``gait/status`` and the CPU per frame of ``process`` (``time.process_time``
in the process that ran it). Independent runs go to ``--jobs`` worker processes (default 2).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from gait_eval import fit_score, sysinfo
from gait_eval.paths import data_root, workspace_root

ROOT = workspace_root()
#: Rows in report order, and their labels.
ROWS = ('prior_true', 'prior_contact', 'bound', 'prior', 'prior_live', 'offline', 'live', 'per_frame')
LABELS = {'prior_true': 'prior, true phase', 'prior_contact': 'prior, true contacts',
          'bound': 'bound: best scale + offset', 'prior': 'prior, own phase', 'prior_live': 'prior, own phase, live',
          'offline': 'tuned offline',
          'live': 'tuned live', 'per_frame': 'per-frame'}
#: The rows computed from the truth alone (no ``process`` run): joint angles only.
TRUTH_ROWS = ('prior_true', 'prior_contact', 'bound')
#: The ``process`` rows: keyword arguments of process_bag (``mode`` goes into the fitter's parameters).
PROCESS_ROWS: dict[str, dict[str, Any]] = {'prior': {'prior_only': True}, 'prior_live': {'prior_only': True, 'online': True},
                                           'offline': {}, 'live': {'online': True},
                                           'per_frame': {'mode': 'per_frame'}}
#: Targets on the mocap_renders sequences (deg, IoU, F1).
TARGETS = {'no_worse_deg': 0.2, 'hip_knee_mean': 5.0, 'hip_knee_each': 7.0, 'shoulder_elbow_mean': 8.0,
           'shoulder_elbow_each': 10.0, 'f1': 0.95, 'iou': 0.75, 'dev_f1': 1.0}
#: Frame rate and camera of the project's own renders (640x480, f = 600 px, optical centre 1 m above the floor).
RENDER_FPS = 30.0
RENDER_SIZE = (640, 480)
RENDER_F_PX = 600.0
GROUP_TITLES = {'mocap': 'Real mocap walks of other people (mocap_renders)',
                'deepmimic': 'DeepMimic walks drawn with capsule bodies that are not the fitter\'s',
                'synthetic': 'Regression only: the fitter\'s own synthesis (its body and motion model)',
                'casia': 'CASIA-B subject 001 (no angle truth)', 'davis': 'DAVIS lucia (no angle truth)'}


@dataclass
class Sequence:
    """One walk to import and process."""

    name: str
    group: str  # 'mocap', 'deepmimic', 'synthetic', 'casia', 'davis'
    what: str
    #: A folder with frames/, masks/, camera.yaml, gt.json (rendered into the work folder when ``render`` is set).
    folder: Path | None = None
    #: ('capsule' | 'synthetic', kwargs) to render the folder first.
    render: tuple[str, dict[str, Any]] | None = None
    #: Footage for import (video or image folder) and its masks / empty-scene clip, for labelled walks.
    source: Path | None = None
    masks: Path | None = None
    background: Path | None = None
    #: Key-frame labels (gait_eval.bench_keyframes.Labels) of a walk without angle truth.
    labels: object | None = None
    fps: float | None = None
    #: Keep the model masks of :func:`overlay_frames` (for the overlay plot).
    plot: bool = False

    @property
    def has_angles(self) -> bool:
        return self.group in ('mocap', 'deepmimic', 'synthetic')


def render_camera():
    from gait_common.camera import CameraModel

    w, h = RENDER_SIZE
    K = np.array([[RENDER_F_PX, 0.0, w / 2], [0.0, RENDER_F_PX, h / 2], [0.0, 0.0, 1.0]])
    return CameraModel(K, w, h)


def capsule_bodies() -> dict:
    """The capsule bodies of the DeepMimic sequences: builds and clothes unlike the fitter's body model."""
    from gait_sim.capsule_render import CapsuleBody

    return {
        'jacket': CapsuleBody(height_m=1.72, thigh_scale=0.97, shank_scale=1.05, pelvis_depth_m=0.31,
                              chest_depth_m=0.33, thigh_radius_m=(0.095, 0.065), torso_below_hips_m=0.12),
        'coat': CapsuleBody(height_m=1.62, thigh_scale=1.04, shank_scale=0.94, upper_arm_scale=0.92,
                            pelvis_depth_m=0.37, chest_depth_m=0.35, torso_below_hips_m=0.22,
                            thigh_radius_m=(0.11, 0.075), shank_radius_m=(0.065, 0.045), head_radius_m=0.115,
                            shirt=(60, 70, 140), trousers=(110, 100, 90), sleeves=False),
        'slim': CapsuleBody(height_m=1.86, thigh_scale=1.05, shank_scale=1.06, trunk_scale=0.96,
                            forearm_scale=1.06, pelvis_depth_m=0.23, chest_depth_m=0.25,
                            thigh_radius_m=(0.075, 0.05), shank_radius_m=(0.048, 0.035),
                            upper_arm_radius_m=(0.042, 0.035), forearm_radius_m=(0.034, 0.026),
                            shirt=(40, 140, 60), trousers=(40, 40, 40), head_radius_m=0.1),
    }


#: DeepMimic sequences: (name, file, start s, time compression, frames, direction, depth m, body, what).
DEEPMIMIC = (
    ('dm-walk-jacket', 'humanoid3d_walk.txt', 0.0, 1.0, 105, 1, 5.5, 'jacket',
     'the looping walk at its own speed; jacket, slim trousers, longer shanks; right-going'),
    ('dm-walk-fast-coat', 'humanoid3d_walk.txt', 0.4, 1.2, 100, -1, 5.0, 'coat',
     'the looping walk time-compressed 1.2x; long coat, wide trousers, bare arms, short upper arms; left-going'),
    ('dm-long-walk-slim', 'humanoid3d_long_walk1.txt', 11.2, 1.0, 110, 1, 6.0, 'slim',
     'the long walk from 11.2 s (real step-to-step variation); tall and slim; right-going'),
)


def find_sequences(data: Path) -> tuple[list[Sequence], list[str]]:
    """Every sequence whose data is present, and a reason for each group that is absent."""
    from gait_eval import bench_keyframes

    seqs, skipped = [], []
    mr = data / 'mocap_renders'
    folders = sorted(p for p in mr.glob('*') if (p / 'gt.json').is_file()) if mr.is_dir() else []
    if not folders:
        skipped.append(f'mocap_renders: no folder with a gt.json under {mr}')
    for p in folders:
        g = json.loads((p / 'gt.json').read_text())
        seqs.append(Sequence(p.name, 'mocap', str(g.get('source', '')), folder=p, fps=float(g.get('fps', 30.0))))
    dm = data / 'deepmimic_walk'
    for name, file, t0, speed, n, direction, depth, body, what in DEEPMIMIC:
        if not (dm / file).is_file():
            skipped.append(f'{name}: {dm / file} not found')
            continue
        seqs.append(Sequence(name, 'deepmimic', what, fps=RENDER_FPS,
                             render=('capsule', dict(path=str(dm / file), t0=t0, speed=speed, n_frames=n,
                                                     direction=direction, depth=depth, body=body))))
    seqs.append(Sequence('own-synthesis', 'synthetic',
                         'the fitter\'s own body and motion curves: kappa 1.1, knee x1.15, shoulder x1.3 +5 deg, '
                         'elbow x0.9, 110 steps/min, 1.75 m, right-going (regression only)', fps=RENDER_FPS,
                         render=('synthetic', dict(n_frames=100, fps=RENDER_FPS, height_m=1.75,
                                                   cadence_steps_per_min=110.0, kappa=1.1, knee_scale=1.15,
                                                   shoulder_scale=1.3, shoulder_offset_deg=5.0, elbow_scale=0.9,
                                                   direction=1, depth_y_m=5.5, start_phase=0.1))))
    found = bench_keyframes.sequences(data)
    if not any(n.startswith('casia') for n, _ in found):
        skipped.append(f'CASIA-B: no labelled walk under {data / "casia_b_090"}')
    if not any(n.startswith('davis') for n, _ in found):
        skipped.append(f'DAVIS lucia: not found under {data / "davis_lucia"}')
    for name, spec in found:
        group = 'casia' if name.startswith('casia') else 'davis'
        seqs.append(Sequence(name.replace('_', '-'), group,
                             'masks by the project\'s segmenter, background from the empty-room clip'
                             if group == 'casia' else 'hand-annotated masks, panning camera',
                             source=Path(spec['source']), masks=spec.get('masks'), background=spec.get('background'),
                             labels=spec['labels']))
    return seqs, skipped


# ------------------------------------------------------------------------------------------------------
# Work done in the worker processes


def _render(seq: Sequence, out: Path) -> Path:
    """Draw a rendered sequence's folder (frames, masks, camera.yaml, gt.json); returns it."""
    from gait_sim import render_folder

    if seq.render is None:
        msg = f'{seq.name} is not a rendered sequence'
        raise ValueError(msg)
    kind, kw = seq.render
    cam = render_camera()
    if kind == 'capsule':
        from gait_sim.capsule_render import capsule_walk
        from gait_sim.mocap import load_deepmimic, resample, walk_from_frames

        src = Path(kw['path'])
        loop = 'long' not in src.name
        walk = load_deepmimic(src, loop_cycles=6) if loop else load_deepmimic(src)
        r = resample(walk, RENDER_FPS / kw['speed'])  # sampled at fps / speed, played at fps: speed x the cadence
        i0, n = int(round(kw['t0'] * RENDER_FPS / kw['speed'])), kw['n_frames']
        if r.n_frames < i0 + n:
            msg = f'{src} is too short for {n} frames from {kw["t0"]} s'
            raise ValueError(msg)
        sub = walk_from_frames(r.frames[i0:i0 + n], r.skeleton, dt=kw['speed'] / RENDER_FPS,
                               heading=r.poses[i0:i0 + n, 3], source=src.name)
        cw = capsule_walk(sub, capsule_bodies()[kw['body']], direction=kw['direction'], depth_y_m=kw['depth'])
        render_folder.write_capsule_folder(out, cw, cam, name=seq.name, fps=RENDER_FPS)
    else:
        from gait_sim.synthesis import synthesize_walk

        render_folder.write_synthetic_folder(out, synthesize_walk(**kw), cam, name=seq.name)
    return out


def prepare(seq: Sequence, work: Path) -> dict:
    """Render (if needed) and import one sequence; returns the paths and the import's facts."""
    from gait_bringup.import_footage import import_footage

    d = work / seq.name
    d.mkdir(parents=True, exist_ok=True)
    folder = seq.folder
    if seq.render is not None:
        folder = _render(seq, d / 'render')
    in_bag = d / 'in'
    if folder is not None:
        imp = import_footage(folder / 'frames', in_bag, masks=folder / 'masks', camera_info=folder / 'camera.yaml',
                             fps=seq.fps, overwrite=True)
    else:
        imp = import_footage(seq.source, in_bag, masks=seq.masks, background=seq.background, fps=seq.fps,
                             overwrite=True)
    return {'in_bag': str(in_bag), 'folder': str(folder) if folder else None, 'frames': imp.frames,
            'width': imp.width, 'height': imp.height}


def per_frame_params(path: Path) -> Path:
    """The default parameters file with the fitter's ``mode: per_frame`` (what a user passes as --params)."""
    import yaml

    from gait_bringup.pipeline import load_params

    p = load_params()
    p.setdefault('gait_fitter', {})['mode'] = 'per_frame'
    path.write_text(yaml.safe_dump({node: {'ros__parameters': v} for node, v in p.items()}, sort_keys=False))
    return path


def labelled_score(out: fit_score.FitOutput, lab) -> dict:
    """IoU and key-frame scores of a walk with key-frame labels only (``bench_keyframes.Labels``: the person is
    in view over ``first..last``)."""
    fitted = sorted(i for i, s in out.statuses.items() if s.outcome == fit_score.OUTCOME_FITTED)
    in_view = [i for i in fitted if lab.first <= i <= lab.last]
    res = {'frames': lab.last - lab.first + 1, 'fitted': len(in_view), 'fitted_all': len(fitted),
           'iou': float(np.mean([out.ious.get(i, 0.0) for i in range(lab.first, lab.last + 1)])),
           'iou_fitted_all': float(np.mean([out.ious[i] for i in fitted if i in out.ious])) if fitted else math.nan}
    for tol in (1, 2):
        res[f'key_frames_{tol}'] = fit_score.match_key_frames(out.key_frames, lab.frames, tol=tol, lo=lab.first,
                                                              hi=lab.last)
    res['key_frames'] = dict(res['key_frames_2'], found=list(out.key_frames), truth=list(lab.frames))
    res['footprints'] = {'published': len(out.footprints)}
    res['factors'] = fit_score.factors_of([out.statuses[i] for i in in_view])
    return res


def run_row(seq: Sequence, row: str, prep: dict, work: Path) -> dict:
    """``process`` one input bag as ``row`` and score the output."""
    from gait_bringup.pipeline import load_params
    from gait_bringup.process import process_bag

    kw = dict(PROCESS_ROWS[row])
    mode = kw.pop('mode', None)
    params = load_params(per_frame_params(work / seq.name / 'per_frame.yaml')) if mode == 'per_frame' else None
    out_bag = work / seq.name / row
    summary, report = process_bag(prep['in_bag'], out_bag, params=params, overwrite=True, **kw)
    if report.errors or report.truncated:
        msg = f'{seq.name}/{row}: reading the input bag failed: {report.summary()} {report.errors}'
        raise RuntimeError(msg)
    if seq.has_angles:
        gt = fit_score.load_ground_truth(Path(prep['folder']) / 'gt.json')
        keep = set(overlay_frames(gt)) if seq.plot and row in PLOT_ROWS else set()
        out = fit_score.read_output(out_bag, fit_score.load_masks(Path(prep['folder']) / 'masks'), keep_masks=keep)
        res = fit_score.score_output(out, gt)
        res['angles'] = np.array([out.poses[i][4:] if i in out.poses else np.full(8, np.nan) for i in gt.person_frames])
        if keep:
            res['overlay_masks'] = out.model_masks
    else:
        out = fit_score.read_output(out_bag, fit_score.masks_of_bag(prep['in_bag']))
        res = labelled_score(out, seq.labels)
    n = max(summary.frames_in, 1)
    t = summary.stage_cpu_s
    if t is None:
        msg = 'process_bag returned a summary without per-stage CPU times'
        raise RuntimeError(msg)
    res['cpu_ms'] = {'tracker': 1e3 * t.tracker / n, 'keyframes': 1e3 * t.keyframes / n, 'fitter': 1e3 * t.fitter / n,
                     'total': 1e3 * (t.tracker + t.keyframes + t.fitter) / n}
    res['wall_s'] = summary.wall_s
    res['out_bag'] = str(out_bag)
    return res


def _prepare_job(seq: Sequence, work: str) -> tuple[str, dict]:
    return seq.name, prepare(seq, Path(work))


def _row_job(seq: Sequence, row: str, prep: dict, work: str) -> tuple[str, str, dict]:
    return seq.name, row, run_row(seq, row, prep, Path(work))


# ------------------------------------------------------------------------------------------------------
# Driving the runs


def run_all(seqs: list[Sequence], *, rows: tuple[str, ...], work: Path, jobs: int = 2,
            log=print) -> tuple[dict, list[str]]:
    """Prepare every sequence and run every row: ``({name: {'prep': ..., 'rows': {row: score}}}, failures)``.

    A failing import or run is logged and listed in ``failures``; the other runs go on.
    """
    results: dict[str, dict] = {s.name: {'rows': {}} for s in seqs}
    failures: list[str] = []
    by_name = {s.name: s for s in seqs}
    proc_rows = [r for r in rows if r in PROCESS_ROWS]
    # Costliest first, so the two workers end together.
    order = sorted(proc_rows, key=lambda r: ('per_frame', 'live', 'offline', 'prior_live', 'prior').index(r))
    ctx = get_context('spawn')
    with ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx) as pool:
        pending: dict[Future[tuple[str, dict] | tuple[str, str, dict]], tuple[str, str]] = {
            pool.submit(_prepare_job, s, str(work)): (s.name, 'import') for s in seqs}
        while pending:
            fut = next(as_completed(pending))
            what = pending.pop(fut)
            try:
                res = fut.result()
            except Exception as err:  # noqa: BLE001 - reported with the run it belongs to; the others go on
                failures.append(f'{what[0]} {what[1]}: {type(err).__name__}: {err}')
                log(f'!! {what[0]} {what[1]} failed: {type(err).__name__}: {err}')
                continue
            if len(res) == 2:  # a prepared sequence: queue its rows
                name, prep = res
                results[name]['prep'] = prep
                log(f'-- {name}: imported {prep["frames"]} frames ({prep["width"]}x{prep["height"]})')
                for r in order:
                    pending[pool.submit(_row_job, by_name[name], r, prep, str(work))] = (name, r)
            else:
                name, row, score = res
                results[name]['rows'][row] = score
                log(f'   {name:22s} {row:10s} ' + row_text(score))
    for s in seqs:
        if not (s.has_angles and 'prep' in results[s.name]):
            continue
        gt = fit_score.load_ground_truth(Path(results[s.name]['prep']['folder']) / 'gt.json')
        for row, at in (('prior_true', 'key_frames'), ('prior_contact', 'contacts'), ('bound', 'key_frames')):
            if row in rows and (at == 'key_frames' or len(gt.initial_contacts) >= 2):
                results[s.name]['rows'][row] = fit_score.model_bound(gt, at=at) if row == 'bound' else \
                    fit_score.prior_true_phase(gt, at=at)
                log(f'   {s.name:22s} {row:10s} ' + row_text(results[s.name]['rows'][row]))
        results[s.name]['rows'] = {r: results[s.name]['rows'][r] for r in rows if r in results[s.name]['rows']}
    return results, failures


def _f(v, spec: str = '.1f') -> str:
    return 'n/a' if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def row_text(r: dict) -> str:
    parts = []
    if 'hip_knee' in r:
        parts.append(f'hip+knee {_f(r["hip_knee"])} shoulder+elbow {_f(r["shoulder_elbow"])} deg')
    if 'iou' in r:
        parts.append(f'IoU {_f(r["iou"], ".3f")}')
    if 'key_frames' in r:
        parts.append(f'F1 {_f(r["key_frames"]["f1"], ".2f")}')
    if 'cpu_ms' in r:
        parts.append(f'CPU {_f(r["cpu_ms"]["total"])} ms/frame')
    return '  '.join(parts)


# ------------------------------------------------------------------------------------------------------
# Summaries and verdicts


def _mean(vals) -> float:
    v = [x for x in vals if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else math.nan


def group_means(results: dict, names: list[str], rows: tuple[str, ...]) -> dict:
    """Mean over the sequences of each row's hip+knee, shoulder+elbow, per joint, IoU and F1 (NaN-skipping)."""
    out = {}
    for row in rows:
        rs = [results[n]['rows'][row] for n in names if row in results[n]['rows']]
        if not rs:
            continue
        m: dict[str, Any] = {k: _mean([r.get(k, math.nan) for r in rs]) for k in ('hip_knee', 'shoulder_elbow', 'iou')}
        m['rmse'] = {j: _mean([r['rmse'][j] for r in rs if 'rmse' in r]) for j in fit_score.JOINTS}
        m['f1'] = _mean([r['key_frames']['f1'] for r in rs if 'key_frames' in r])
        m['cpu_ms'] = _mean([r['cpu_ms']['total'] for r in rs if 'cpu_ms' in r])
        out[row] = m
    return out


def _key(v: float) -> float:
    """Sort key that puts NaN (a missing run) first, as the worst."""
    return -math.inf if not math.isfinite(v) else v


def verdicts(results: dict, mocap: list[str], dev: list[str]) -> list[tuple[str, str, str]]:
    """(target, measured, verdict) of the accuracy targets (:data:`TARGETS`), on this run."""
    T = TARGETS
    out: list[tuple[str, str, str]] = []
    if not mocap:
        return out

    def rows_of(n):
        return results[n]['rows']

    def val(n, row, key):  # NaN for a run that is missing (failed)
        r = rows_of(n).get(row)
        return math.nan if r is None else (r['key_frames']['f1'] if key == 'f1' else r.get(key, math.nan))

    means = group_means(results, mocap, ROWS)
    for tuned in ('offline', 'live'):
        # each tuned row against the prior run the same way (live against live), where the run has it
        ref = 'prior_live' if tuned == 'live' and 'prior_live' in means else 'prior'
        if tuned not in means or ref not in means:
            continue
        for g, label in (('hip_knee', 'hip+knee'), ('shoulder_elbow', 'shoulder+elbow')):
            diffs = [(n, val(n, tuned, g) - val(n, ref, g)) for n in mocap
                     if math.isfinite(val(n, tuned, g) - val(n, ref, g))]
            worst = max(diffs, key=lambda d: d[1]) if diffs else None
            bad = [n for n, d in diffs if d > T['no_worse_deg']]
            mt, mp = means[tuned][g], means[ref][g]
            ok = not bad and mt < mp
            ref_text = 'the prior with its own phase' + (', live' if ref == 'prior_live' else '')
            out.append((f'{LABELS[tuned]} never worse than {ref_text} by > {T["no_worse_deg"]} deg, '
                        f'{label}, and better on the mean',
                        f'mean {_f(mt)} vs {_f(mp)}; worst {worst[0]} {worst[1]:+.1f}' if worst else 'n/a',
                        'holds' if ok else 'misses (' + (f'worse on {", ".join(bad)}' if bad else 'not better on the mean')
                        + (', not better on the mean' if bad and not mt < mp else '') + ')'))
        for g, label, mean_t, each_t in (('hip_knee', 'hip+knee', T['hip_knee_mean'], T['hip_knee_each']),
                                         ('shoulder_elbow', 'shoulder+elbow', T['shoulder_elbow_mean'],
                                          T['shoulder_elbow_each'])):
            vals = [(n, val(n, tuned, g)) for n in mocap if math.isfinite(val(n, tuned, g))]
            m = means[tuned][g]
            over = [n for n, v in vals if v > each_t]
            worst = max(vals, key=lambda x: x[1]) if vals else ('', math.nan)
            out.append((f'{LABELS[tuned]} {label} RMSE <= {mean_t:g} deg on the mean, <= {each_t:g} on each',
                        f'mean {_f(m)}; worst {worst[0]} {_f(worst[1])}',
                        'holds' if m <= mean_t and not over else
                        'misses (' + ', '.join(([f'mean {m - mean_t:+.1f}'] if m > mean_t else [])
                                               + [f'{n} {v:.1f}' for n, v in vals if v > each_t]) + ')'))
        ious = [(n, val(n, tuned, 'iou')) for n in mocap]
        low = [(n, v) for n, v in ious if not v >= T['iou']]
        out.append((f'{LABELS[tuned]} model IoU >= {T["iou"]:.2f} on every sequence',
                    f'mean {_f(means[tuned]["iou"], ".3f")}; lowest '
                    + ' '.join(f'{n} {_f(v, ".3f")}' for n, v in [min(ious, key=lambda x: _key(x[1]))]),
                    'holds' if not low else f'misses on {len(low)} of {len(ious)}'))
    f1 = [(n, val(n, 'offline', 'f1')) for n in mocap]
    if f1:
        low = [(n, v) for n, v in f1 if not v >= T['f1']]
        out.append((f'key-frame F1(+-2) >= {T["f1"]:.2f} on every sequence',
                    ', '.join(f'{n} {_f(v, ".2f")}' for n, v in f1),
                    'holds' if not low else 'misses (' + ', '.join(f'{n} {v:.2f}' for n, v in low) + ')'))
    dev_f1 = [(n, val(n, 'offline', 'f1')) for n in dev]
    if dev_f1:
        low = [(n, v) for n, v in dev_f1 if not v >= T['dev_f1']]
        out.append((f'CASIA-B / DAVIS dev walks: key-frame F1(+-2) = {T["dev_f1"]:.2f} on every walk',
                    f'{len(dev_f1) - len(low)} of {len(dev_f1)} at 1.00',
                    'holds' if not low else 'misses (' + ', '.join(f'{n} {v:.2f}' for n, v in low) + ')'))
    return out


# ------------------------------------------------------------------------------------------------------
# Plots (of the project's own renders only)


def curve_plot(results: dict, name: str, path: Path, rows=('prior', 'offline', 'per_frame')) -> None:
    """Truth and fitted angles of one side over the person frames of a rendered sequence (cv2 only)."""
    import cv2

    gt = fit_score.load_ground_truth(Path(results[name]['prep']['folder']) / 'gt.json')
    truth = gt.angles[gt.person_frames]
    colours = {'truth': (0, 0, 0), 'prior': (200, 80, 200), 'offline': (40, 160, 40), 'live': (200, 140, 0),
               'per_frame': (0, 140, 255)}
    panels = []
    W, H, pad = 520, 170, 34
    for j, joint in enumerate(fit_score.JOINTS):
        k = 2 * j + 1  # the right side
        series = {'truth': truth[:, k]}
        for r in rows:
            s = results[name]['rows'].get(r)
            if s is None or 'angles' not in s:
                continue
            a = fit_score.swap_sides(s['angles']) if s['swapped'] else s['angles']
            series[r] = a[:, k]
        allv = np.degrees(np.concatenate([v[np.isfinite(v)] for v in series.values()]))
        if allv.size == 0:
            continue
        lo, hi = float(allv.min()) - 3, float(allv.max()) + 3
        img = np.full((H, W, 3), 255, np.uint8)
        n = len(truth)

        def px(i, v, lo=lo, hi=hi, n=n):
            return int(pad + (W - pad - 8) * i / max(n - 1, 1)), int(8 + (H - 30) * (hi - v) / (hi - lo))

        for g in range(int(math.ceil(lo / 20) * 20), int(hi) + 1, 20):
            y = px(0, g)[1]
            cv2.line(img, (pad, y), (W - 8, y), (225, 225, 225), 1)
            cv2.putText(img, f'{g}', (2, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (90, 90, 90), 1, cv2.LINE_AA)
        for label, v in series.items():
            pts = [px(i, math.degrees(x)) for i, x in enumerate(v) if math.isfinite(x)]
            if len(pts) > 1:
                cv2.polylines(img, [np.array(pts, np.int32)], False, colours.get(label, (0, 0, 255)),
                              2 if label == 'truth' else 1, cv2.LINE_AA)
        cv2.putText(img, f'r {joint} (deg) over the person frames', (pad, H - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1, cv2.LINE_AA)
        panels.append(img)
    if not panels:
        return
    grid = np.vstack([np.hstack(panels[i:i + 2]) if len(panels[i:i + 2]) == 2 else
                      np.hstack([panels[i], np.full_like(panels[i], 255)]) for i in range(0, len(panels), 2)])
    legend = np.full((24, grid.shape[1], 3), 255, np.uint8)
    x = 8
    for label in ['truth', *rows]:
        cv2.line(legend, (x, 12), (x + 24, 12), colours.get(label, (0, 0, 255)), 2)
        text = 'truth' if label == 'truth' else LABELS[label]
        cv2.putText(legend, text, (x + 30, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        x += 40 + 9 * len(text)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.vstack([legend, grid]))


#: Rows whose model outlines the overlay plot shows.
PLOT_ROWS = ('prior', 'offline')


def overlay_frames(gt: fit_score.GroundTruth, n: int = 5) -> list[int]:
    """``n`` person frames spread over the last 70 % of a sequence (after the first key frames)."""
    person = list(gt.person_frames)
    return sorted({person[int(round(x))] for x in np.linspace(len(person) * 0.3, len(person) - 1, n)})


def overlay_plot(results: dict, name: str, path: Path) -> None:
    """Model outlines of :data:`PLOT_ROWS` over :func:`overlay_frames` of a rendered sequence (our own render)."""
    import cv2

    folder = Path(results[name]['prep']['folder'])
    frames = overlay_frames(fit_score.load_ground_truth(folder / 'gt.json'))
    colours = {'prior': (200, 80, 200), 'offline': (40, 200, 40), 'live': (200, 140, 0), 'per_frame': (0, 140, 255)}
    outlines = {r: results[name]['rows'][r]['overlay_masks'] for r in PLOT_ROWS
                if 'overlay_masks' in results[name]['rows'].get(r, {})}
    def imread(path: Path, flags: int) -> np.ndarray:
        img = cv2.imread(str(path), flags)
        if img is None:
            msg = f'cannot read {path}'
            raise FileNotFoundError(msg)
        return img

    tiles = []
    sil = {i: imread(folder / 'masks' / f'{i:05d}.png', cv2.IMREAD_GRAYSCALE) > 127 for i in frames}
    rows_any = np.flatnonzero(np.any([m.any(axis=1) for m in sil.values()], axis=0))
    for i in frames:
        img = imread(folder / 'frames' / f'{i:05d}.jpg', cv2.IMREAD_COLOR)
        m = sil[i]
        for r, by_frame in outlines.items():
            mm = by_frame.get(i)
            if mm is not None:
                cs, _ = cv2.findContours(mm.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
                cv2.drawContours(img, cs, -1, colours.get(r, (0, 0, 255)), 1)
        xs = np.nonzero(m)[1]
        cx, y0, y1 = int(xs.mean()), max(0, rows_any[0] - 15), min(img.shape[0], rows_any[-1] + 15)
        half = (y1 - y0) // 3
        x0 = int(np.clip(cx - half, 0, img.shape[1] - 2 * half))
        tiles.append(img[y0:y1, x0:x0 + 2 * half])
    strip = np.hstack([cv2.copyMakeBorder(t, 0, 0, 0, 2, cv2.BORDER_CONSTANT, value=(255, 255, 255)) for t in tiles])
    legend = np.full((26, strip.shape[1], 3), 255, np.uint8)
    x = 8
    for r in outlines:
        cv2.line(legend, (x, 13), (x + 24, 13), colours.get(r, (0, 0, 255)), 2)
        cv2.putText(legend, LABELS[r], (x + 30, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        x += 50 + 11 * len(LABELS[r])
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.vstack([legend, strip]))


# ------------------------------------------------------------------------------------------------------
# Report


def machine_info() -> dict:
    import cv2

    commit = sysinfo.git(ROOT, 'rev-parse', '--short=12', 'HEAD') or 'unknown'
    dirty = [ln.split(maxsplit=1)[-1] for ln in sysinfo.git(
        ROOT, 'status', '--porcelain', '--untracked-files=no', '--', 'src').splitlines()]
    return {'date': time.strftime('%Y-%m-%d %H:%M:%S %Z'), 'cpu': sysinfo.cpu_model() or platform.processor(),
            'cores': os.cpu_count(), 'platform': platform.platform(), 'python': platform.python_version(),
            'numpy': np.__version__, 'cv2': cv2.__version__, 'commit': commit, 'dirty': dirty,
            'loadavg': sysinfo.loadavg()}


def _bound_text(b: dict) -> str:
    """The fitted scales and offsets of a ``bound`` row, short."""
    parts = [f'shift {b["shift"]:+.3f}']
    parts += [f'{j} {b[j][0]:.2f} {b[j][1]:+.1f} deg' for j in fit_score.JOINTS if math.isfinite(b[j][0])]
    return ', '.join(parts)


def _factor_text(r: dict) -> str:
    if 'bound' in r:
        return _bound_text(r['bound'])
    f = r.get('factors') or {}
    if not f or not math.isfinite(f.get('knee_scale', {}).get('median', math.nan)):
        return '-'

    def one(key, spec='.2f'):
        v = f.get(key)
        if v is None:
            return None
        s = format(v['median'], spec)
        s += f' ({format(v["min"], spec)}..{format(v["max"], spec)})' if v['max'] - v['min'] > 0.005 else ''
        sd = f.get(key[:-len('_deg')] + '_sd_deg' if key.endswith('_deg') else key + '_sd')
        if sd is not None and math.isfinite(sd['median']):  # the fitter's confidence, where it publishes one
            s += f' +-{sd["median"]:.2f}'
        return s

    parts = [f'kappa {one("kappa")}', f'knee {one("knee_scale")}', f'shoulder {one("shoulder_scale")}',
             f'elbow {one("elbow_scale")}']
    parts += [f'{k[:-len("_offset_deg")].replace("_", " ")} offset {one(k, "+.1f")} deg' for k in f
              if k.endswith('_offset_deg')]
    parts += [f'{k[:-len("_scale")]} {one(k)}' for k in f
              if k.endswith('_scale') and k not in ('knee_scale', 'shoulder_scale', 'elbow_scale')]
    if 'trunk_lean_deg' in f and math.isfinite(f['trunk_lean_deg']['median']):
        parts.append(f'trunk lean {one("trunk_lean_deg", "+.1f")} deg')
    if 'person_height_m' in f:
        parts.append(f'height {one("person_height_m")} m')
    return ', '.join(parts)


def _angle_tables(results: dict, names: list[str], rows: tuple[str, ...], *, mean: bool) -> list[str]:
    L = []
    cols = [r for r in rows if any(r in results[n]['rows'] for n in names)]
    for key, title in (('hip_knee', 'hip+knee RMSE (deg)'), ('shoulder_elbow', 'shoulder+elbow RMSE (deg)'),
                       ('iou', 'model IoU'), ('f1', 'key-frame F1 (+-2)')):
        use = [c for c in cols if c not in TRUTH_ROWS or key in ('hip_knee', 'shoulder_elbow')]
        L += [f'**{title}**', '', '| sequence | ' + ' | '.join(LABELS[c] for c in use) + ' |',
              '|---|' + '---|' * len(use)]
        for n in names:
            cells = []
            for c in use:
                r = results[n]['rows'].get(c)
                if r is None:
                    cells.append('')
                elif key == 'f1':
                    cells.append(_f(r['key_frames']['f1'], '.2f'))
                else:
                    cells.append(_f(r.get(key), '.3f' if key == 'iou' else '.1f'))
            L.append(f'| {n} | ' + ' | '.join(cells) + ' |')
        if mean and len(names) > 1:
            m = group_means(results, names, tuple(use))
            L.append('| **mean** | ' + ' | '.join(
                f'**{_f(m[c]["f1" if key == "f1" else key], ".3f" if key == "iou" else (".2f" if key == "f1" else ".1f"))}**'
                if c in m else '' for c in use) + ' |')
        L.append('')
    return L


def _detail_table(results: dict, names: list[str], rows: tuple[str, ...]) -> list[str]:
    L = ['| sequence | row | hip | knee | shoulder | elbow | IoU | fitted | key frames found (true) | footprints '
         'found/true | factors (median over the fitted frames, range) | CPU ms/frame (fitter) |',
         '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for n in names:
        for row in rows:
            r = results[n]['rows'].get(row)
            if r is None:
                continue
            rm = r.get('rmse', {})
            kf = r.get('key_frames')
            fp = r.get('footprints', {})
            cpu = r.get('cpu_ms')
            L.append(f'| {n} | {LABELS[row]}{" (l/r swapped)" if r.get("swapped") else ""} | '
                     + ' | '.join(_f(rm.get(j, math.nan)) for j in fit_score.JOINTS)
                     + f' | {_f(r.get("iou", math.nan), ".3f")} | {r.get("fitted", "")}/{r.get("frames", "")} | '
                     + (f'{kf["found"]} ({kf["truth"]})' if kf else '') + ' | '
                     + (f'{fp["found"]}/{fp["truth"]}' if 'found' in fp else '') + f' | {_factor_text(r)} | '
                     + (f'{_f(cpu["total"])} ({_f(cpu["fitter"])})' if cpu else '-') + ' |')
    L.append('')
    return L


def _cpu_table(results: dict, groups: dict[str, list[str]], rows: tuple[str, ...]) -> list[str]:
    proc = [r for r in rows if r in PROCESS_ROWS]
    L = ['| sequences | ' + ' | '.join(f'{LABELS[r]}: total (fitter)' for r in proc) + ' |', '|---|' + '---|' * len(proc)]
    for g, names in groups.items():
        if not names:
            continue
        cells = []
        for r in proc:
            tot = _mean([results[n]['rows'][r]['cpu_ms']['total'] for n in names if r in results[n]['rows']])
            fit = _mean([results[n]['rows'][r]['cpu_ms']['fitter'] for n in names if r in results[n]['rows']])
            cells.append(f'{_f(tot)} ({_f(fit)})')
        L.append(f'| {g} ({len(names)}) | ' + ' | '.join(cells) + ' |')
    L.append('')
    return L


def _labelled_table(results: dict, names: list[str], rows: tuple[str, ...]) -> list[str]:
    proc = [r for r in rows if r in PROCESS_ROWS]
    L = ['| walk | key frames found (labels) | F1 +-1 | F1 +-2 | footprints | '
         + ' | '.join(f'IoU {LABELS[r]}' for r in proc) + ' |', '|---|---|---|---|---|' + '---|' * len(proc)]
    for n in names:
        rs = results[n]['rows']
        ref = rs.get('offline') or next(iter(rs.values()))
        kf = ref['key_frames']
        L.append(f'| {n} | {kf["found"]} ({kf["truth"]}) | {_f(ref["key_frames_1"]["f1"], ".2f")} | '
                 f'{_f(ref["key_frames_2"]["f1"], ".2f")} | {ref["footprints"]["published"]} | '
                 + ' | '.join(f'{_f(rs[r]["iou"], ".3f")} ({_f(rs[r]["iou_fitted_all"], ".3f")})' if r in rs else ''
                              for r in proc) + ' |')
    if len(names) > 1:
        L.append('| **mean** | | | | | ' + ' | '.join(
            f'**{_f(_mean([results[n]["rows"][r]["iou"] for n in names if r in results[n]["rows"]]), ".3f")}** '
            f'({_f(_mean([results[n]["rows"][r]["iou_fitted_all"] for n in names if r in results[n]["rows"]]), ".3f")})'
            for r in proc) + ' |')
    L.append('')
    return L


SOURCES = [
    ('mocap_renders / mocap-cmu-0201', 'CMU Graphics Lab Motion Capture Database, subject 02 trial 01, rendered by a '
     'renderer that is not the project\'s', 'free for research and commercial use, credit the CMU Graphics Lab'),
    ('mocap_renders / mocap-bandai-*', 'Bandai-Namco-Research-Motiondataset (Kobayashi et al. 2023)', 'CC BY-NC 4.0'),
    ('mocap_renders / mocap-gaitkit-stroke', 'Van Criekinge et al., Sci Data 2023 (gaitkit 1.5.0 example data)',
     'CC BY 4.0'),
    ('deepmimic_walk', 'xbpeng/DeepMimic motion files (mocap from CMU / SFU), drawn here by gait_sim.capsule_render',
     'MIT'),
    ('casia_b_090', 'CASIA Gait Database B (Yu, Tan, Tan, ICPR 2006), subject 001, 90 deg', 'academic research use'),
    ('davis_lucia', 'DAVIS 2016 (Perazzi et al., CVPR 2016), lucia', 'CC BY-NC 4.0'),
]


def write_markdown(path: Path, results: dict, seqs: list[Sequence], *, rows: tuple[str, ...], machine: dict,
                   command: str, wall_s: float, skipped: list[str], plots: list[tuple[str, str]], jobs: int) -> str:
    groups = {g: [s.name for s in seqs if s.group == g and results[s.name]['rows']] for g in GROUP_TITLES}
    mocap, dev = groups['mocap'], groups['casia'] + groups['davis']
    M = machine
    L = ['# Fitting accuracy on independent ground truth', '',
         'Generated by `make bench-fitting` (`python -m gait_eval.bench_fitting`); do not edit by hand. Figures are '
         'of one run on a shared machine; nothing here is asserted by a test.', '',
         f'- Command: `{command}`',
         f'- Commit: `{M["commit"]}`' + (f' with uncommitted changes in {", ".join(f"`{d}`" for d in M["dirty"])}'
                                          if M['dirty'] else ' (sources clean)'),
         f'- Machine: {M["cpu"]}, {M["cores"]} cores, {M["platform"]}; Python {M["python"]}, numpy {M["numpy"]}, '
         f'OpenCV {M["cv2"]}',
         f'- Date: {M["date"]}; load average (1, 5, 15 min) at the start {M["loadavg"]}, at the end '
         f'{M.get("loadavg_end", "n/a")} (the machine is shared: CPU figures are per process, '
         f'`time.process_time`); {jobs} worker processes; wall time {wall_s:.0f} s', '']
    for s in skipped:
        L.append(f'- **Skipped**: {s}')
    if skipped:
        L.append('')
    L += ['## Method', '',
          'Each sequence is a folder of frames and masks, imported with the project\'s own `import` '
          '(`--masks`, `--camera-info`, `--fps`; CASIA-B with `--background`, the empty-room clip) and run '
          'through `process` once per row. The output bag is scored with `gait_eval.fit_score` '
          '(`python -m gait_eval.fit_score OUT_BAG GT_JSON`). Rows:', '',
          '- **prior, true phase**: the normative curves (every factor 1, offset 0) at the phase given by the true '
          'key frames, no fitting and no image: the untuned prior with perfect timing;',
          '- **prior, true contacts**: the same at the phase given by the true initial contacts (first frame of each '
          'double-support interval), where the truth has them. The normative curves\' phase 0 is the initial '
          'contact, a frame or two before the key frame (maximal ankle separation); the difference between the two '
          'rows shows how much a frame of timing is worth. The fitter\'s own phase shift can beat both. The contacts '
          'are the renderer\'s `double_support` flags (mocap_renders) or a 2 cm threshold on the lowest sole point '
          '(capsule renders; DeepMimic\'s retargeted walks have double support of one to four frames, so their '
          'contact timing is irregular);',
          '- **bound: best scale + offset**: a scale and an offset per joint (hip, knee, shoulder, elbow; left and '
          'right alike) and one phase shift (within +-0.1 cycle of the true key frames\' phase) fitted by least '
          'squares to the truth itself (`fit_score.model_bound`). Not a method: it is the limit of the motion model, '
          'the least error any fit of these curves can reach, so a tuned row\'s error above it is estimation error '
          'and the bound itself is model error. The fitter has no elbow offset, so the elbow bound is lower than the '
          'fitter could reach; the factors column gives the fitted shift (cycles), scales and offsets;',
          '- **prior, own phase**: `process --prior-only` (kappa, knee, shoulder, elbow and width factors 1, shoulder '
          'offset 0; the fitter\'s own key frames, phase, placement and height);',
          '- **prior, own phase, live**: `process --prior-only --online`, the same held at the prior as the live node '
          'fits (the reference of the tuned live row);',
          '- **tuned offline**: `process` (the defaults: the whole sequence, factors searched once);',
          '- **tuned live**: `process --online` (each frame as the live node fits it);',
          '- **per-frame**: `process --params` with the fitter\'s `mode: per_frame` (a pose search at every frame, '
          'no motion model).', '',
          'Scores, over the `person_frames` of each `gt.json` (the figure wholly in the image):', '',
          '- RMSE (deg) of the sagittal angles in the JointState convention, per joint (left and right pooled), '
          'hip+knee and shoulder+elbow pooled over their four columns, over the fitted frames. Left/right is decided '
          'once per sequence and row: the assignment (as fitted, or legs and arms swapped) with the lower summed '
          'squared error is kept for every frame. `mocap-gaitkit-stroke` has no arm truth (its arms are synthetic).',
          '- IoU: published model mask against the input mask, mean over the person frames (an unfitted one counts 0).',
          '- Key frames: F1 with one-to-one matching within +-2 frames; a detection on a `key_frames_dontcare` frame '
          'counts neither way. Footprints: a true footprint is found when a published one has its mid-stance within '
          '+-4 frames and its image point within 10 % of the person\'s height.',
          '- Factors: kappa, every `*_scale` and `*_offset` field of `gait/status`, the trunk lean and the height, median over the '
          'fitted person frames (range when they change: live, and kappa per key frame), with the posterior SD '
          '(`*_sd`) where `gait/status` has one.',
          '- CPU: `time.process_time()` of the three stages in `process`, per input frame (total, and the fitter '
          'alone).', '',
          'The DeepMimic rows are drawn by `gait_sim.capsule_render`: tapered capsules and a head disc around the '
          'DeepMimic skeleton (its real root motion, trunk and foot roll), segment lengths rescaled along the '
          'skeleton\'s own segments (so the angles stay exact), girths of trousers and a jacket or coat, far-side '
          'limbs darker, a textured wall and tiled floor, Gaussian noise (sigma 2), 640x480, f = 600 px, 30 fps. '
          'The synthetic row is drawn by the fitter\'s own body and motion model: it only shows that the fitter still '
          'recovers its own model, never how it fits people.', '']
    L += ['## Targets', '', 'Measured in this run on the `mocap_renders` sequences (the last line: the CASIA-B and '
          'DAVIS dev walks):', '', '| target | measured | verdict |',
          '|---|---|---|']
    for t, m, v in verdicts(results, mocap, dev):
        L.append(f'| {t} | {m} | {v} |')
    if not mocap:
        L.append('| (no mocap_renders sequence in this run) | | |')
    L += ['', 'The CASIA-B / DAVIS IoU is reported below against the `process` defaults of this run; '
          '`docs/keyframes.md` has the same walks\' mean RQI over all fitted frames from its own run.', '']
    for g, names in groups.items():
        if not names:
            continue
        L += [f'## {GROUP_TITLES[g]}', '']
        if g in ('casia', 'davis'):
            L += ['IoU over the labelled frames where the person is wholly in view (an unfitted one counts 0); in '
                  'brackets over every fitted frame. Key frames do not depend on the fitter row.', '']
            L += _labelled_table(results, names, rows)
            continue
        descr = {s.name: s.what for s in seqs}
        L += ['| sequence | what |', '|---|---|'] + [f'| {n} | {descr[n]} |' for n in names] + ['']
        L += _angle_tables(results, names, rows, mean=True)
        L += ['Per joint, factors and CPU:', ''] + _detail_table(results, names, rows)
    L += ['## CPU per frame (ms, mean over the sequences)', '']
    L += _cpu_table(results, {GROUP_TITLES[g].split(' (')[0]: n for g, n in groups.items()}, rows)
    if plots:
        L += ['## Plots (the project\'s own renders only)', '']
        for title, rel in plots:
            L += [f'{title}:', '', f'![{title}]({rel})', '']
    L += ['## Data sources and licences', '',
          'None of the data is in the repository: it is read from `../shared/data` (or `--data` / `$GAIT_DATA`); '
          'imported bags and outputs go to `out/bench_fitting/` and are deleted unless `--keep` is given. The plots '
          'show only the project\'s own renders.', '',
          '| data | origin | licence |', '|---|---|---|'] + [f'| {a} | {b} | {c} |' for a, b, c in SOURCES] + ['']
    text = '\n'.join(L)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


def headline(results: dict, names: list[str], rows: tuple[str, ...]) -> list[str]:
    """The console headline: hip+knee / shoulder+elbow per sequence and row, and the mean."""
    use = [r for r in rows if any(r in results[n]['rows'] for n in names)]
    w = {r: max(18, len(LABELS[r])) for r in use}

    def cell(x: dict | None) -> str:
        return f'{_f(x["hip_knee"]):>8s} / {_f(x["shoulder_elbow"]):>6s}' if x else ''

    def line(title: str, cells: list[dict | None]) -> str:
        return f'{title:24s} ' + ' '.join(f'{cell(x):>{w[r]}s}' for x, r in zip(cells, use, strict=True))

    lines = [f'{"sequence":24s} ' + ' '.join(f'{LABELS[r]:>{w[r]}s}' for r in use)]
    lines += [line(n, [results[n]['rows'].get(r) for r in use]) for n in names]
    m = group_means(results, names, tuple(use))
    lines.append(line('mean', [m[r] for r in use]))
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--quick', action='store_true',
                    help='only the mocap_renders sequences, without the per-frame row; writes out/bench_fitting/')
    ap.add_argument('--only', default='', help='comma-separated parts of sequence names to run (e.g. cmu,dm-walk)')
    ap.add_argument('--rows', default=','.join(ROWS), help=f'comma-separated rows (default {",".join(ROWS)})')
    ap.add_argument('--jobs', type=int, default=2, help='worker processes for independent runs (default 2)')
    ap.add_argument('--data', default=None, help='walking data, read only (default: $GAIT_DATA, else ../shared/data)')
    ap.add_argument('--out', default=None, help='report folder (default docs/; --quick or --only: out/bench_fitting/)')
    ap.add_argument('--keep', action='store_true',
                    help='keep the imported bags and outputs (out/bench_fitting/work-*, printed at the end)')
    args = ap.parse_args(argv)
    t_wall = time.time()
    rows = tuple(r for r in args.rows.split(',') if r)
    bad = [r for r in rows if r not in ROWS]
    if bad:
        print(f'bench_fitting: unknown rows {bad}; choose from {ROWS}', file=sys.stderr)
        return 2
    if args.quick:
        rows = tuple(r for r in rows if r != 'per_frame')
    data = data_root(args.data)
    seqs, skipped = find_sequences(data)
    if args.quick:
        seqs = [s for s in seqs if s.group == 'mocap']
    if args.only:
        keys = [k for k in args.only.split(',') if k]
        seqs = [s for s in seqs if any(k in s.name for k in keys)]
    if not seqs:
        print(f'bench_fitting: no sequence to run under {data}', file=sys.stderr)
        return 1
    partial = args.quick or bool(args.only)
    out = Path(args.out) if args.out else (ROOT / 'out' / 'bench_fitting' if partial else ROOT / 'docs')
    (ROOT / 'out' / 'bench_fitting').mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix='work-', dir=ROOT / 'out' / 'bench_fitting'))  # one per run
    machine = machine_info()
    print(f'== fitting benchmark: {len(seqs)} sequences x rows {", ".join(rows)}; {args.jobs} workers; commit '
          f'{machine["commit"]}; load {machine["loadavg"]}')
    for s in skipped:
        print(f'== skipped: {s}')
    own = next((s for s in seqs if s.group == 'deepmimic'), None)
    if own is not None:
        own.plot = True
    results, failures = run_all(seqs, rows=rows, work=work, jobs=args.jobs)
    plots = []
    img_dir = out / 'bench'
    if own is not None and results[own.name]['rows']:
        try:
            p = img_dir / f'fitting_curves_{own.name}.png'
            curve_plot(results, own.name, p, rows=tuple(r for r in ('prior', 'offline', 'per_frame') if r in rows))
            plots.append((f'{own.name}: truth and fitted angles (right side)', os.path.relpath(p, out)))
            p = img_dir / f'fitting_overlay_{own.name}.png'
            overlay_plot(results, own.name, p)
            plots.append((f'{own.name}: model outlines over the capsule render', os.path.relpath(p, out)))
        except (KeyError, ValueError, OSError) as err:
            failures.append(f'plots of {own.name}: {err}')
    machine['loadavg_end'] = sysinfo.loadavg()
    cmd = 'make bench-fitting' if argv is None and len(sys.argv) == 1 else \
        'python -m gait_eval.bench_fitting ' + ' '.join(argv if argv is not None else sys.argv[1:])
    md = out / 'fitting.md'
    write_markdown(md, results, seqs, rows=rows, machine=machine, command=cmd, wall_s=time.time() - t_wall,
                   skipped=skipped + [f'failed: {f}' for f in failures], plots=plots, jobs=args.jobs)
    mocap = [s.name for s in seqs if s.group == 'mocap']
    if mocap:
        print('== mocap_renders: hip+knee / shoulder+elbow RMSE (deg)')
        for line in headline(results, mocap, rows):
            print('  ' + line)
    print('== targets')
    dev = [s.name for s in seqs if s.group in ('casia', 'davis')]
    for t, m, v in verdicts(results, mocap, dev):
        print(f'  {t}: {m} -> {v}')
    if args.keep:
        print(f'kept the bags in {work}')
    else:
        shutil.rmtree(work, ignore_errors=True)
    for f in failures:
        print(f'== failed: {f}')
    print(f'wrote {md} ({time.time() - t_wall:.0f} s wall)')
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
