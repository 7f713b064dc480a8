"""Key-frame and footprint accuracy on real walks: `python -m gait_eval.bench_keyframes [--out docs]`.

For each CASIA-B 001 walk (masks by the project's segmenter, background learned from the empty-room
clip) and DAVIS lucia (hand masks), as a new user would: `import` the footage, `process` it, and
compare the published key frames with the hand-checked double-support labels in docs/labels/.

- Key frames: precision / recall / F1 at +-1 and +-2 frames, over the frames where the person is fully
  inside the image (the labelled range, from each label file's header).
- Footprints (CASIA): the reference contact point of each stance is the centroid of the silhouette's
  lowest 3 rows at the middle frame between two labelled key frames (the swing foot is lifted there,
  so the lowest rows are the planted sole). The error of the detected footprint of that stance is the
  image distance divided by the silhouette height. The reference is derived from the silhouette and
  the labels only, not from anything the detector computes.
- The fitted model's mean RQI per walk (target >= 0.70 on the CASIA 001 walks) and the time per frame
  per stage (CPU), from the same `process` run (offline defaults).
A plot per sequence (trajectory, detected key frames and peaks, labels) goes to <out>/bench/.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from gait_common import names
from gait_eval.paths import data_root, workspace_root

ROOT = workspace_root()
LABELS = ROOT / 'docs' / 'labels'
CASIA_WALKS = ('nm-01', 'nm-02', 'nm-03', 'nm-04', 'nm-05', 'nm-06', 'bg-01', 'bg-02', 'cl-01', 'cl-02')


@dataclass
class Labels:
    frames: list[int]
    first: int
    last: int


def read_labels(path: Path) -> Labels:
    text = path.read_text()
    m = re.search(r'frames (\d+)\.\.(\d+)', text)
    if m is None:
        msg = f'{path}: no "frames A..B" range in the header'
        raise ValueError(msg)
    frames = [int(line) for line in text.splitlines() if line.strip() and not line.startswith('#')]
    return Labels(frames, int(m.group(1)), int(m.group(2)))


def match_events(found: list[int], truth: list[int], tol: int, *, lo: int, hi: int) -> tuple[int, int, int]:
    """Greedy one-to-one matching within ``tol`` frames: (true positives, false positives, false negatives).

    Labels exist only where the person is fully in view (``lo..hi``). A detection outside that range
    that matches no label is not counted either way (nothing says whether it is right).
    """
    used = set()
    tp = fp = 0
    for f in sorted(found):
        best = None
        for t in truth:
            if t not in used and abs(f - t) <= tol and (best is None or abs(f - t) < abs(f - best)):
                best = t
        if best is not None:
            used.add(best)
            tp += 1
        elif lo <= f <= hi:
            fp += 1
    return tp, fp, len(truth) - tp


def prf(tp: int, fp: int, fn: int) -> tuple[float, float, float]:
    p = tp / (tp + fp) if tp + fp else math.nan
    r = tp / (tp + fn) if tp + fn else math.nan
    f = 2 * p * r / (p + r) if p + r and not math.isnan(p + r) else math.nan
    return p, r, f


@dataclass
class SeqResult:
    name: str
    frames: int
    width: int
    height: int
    labels: Labels
    key_frames: list[int]
    peaks: list[int]
    footprints: list = field(default_factory=list)
    trajectory: list[tuple[int, float]] = field(default_factory=list)
    scores: dict = field(default_factory=dict)
    fp_errors: list[float] = field(default_factory=list)
    cpu_ms: dict = field(default_factory=dict)
    lag: int = 0
    #: Mean RQI (model / silhouette overlap over union) of the fitted frames, and how many were fitted.
    rqi_mean: float = math.nan
    fitted: int = 0


def reference_contacts(masks: dict[int, np.ndarray], labels: Labels) -> list[tuple[int, np.ndarray, float]]:
    """(mid-stance frame, contact point (x, y) px, silhouette height px) between consecutive labels."""
    out = []
    for a, b in zip(labels.frames, labels.frames[1:], strict=False):
        mid = (a + b) // 2
        m = masks.get(mid)
        if m is None or not m.any():
            continue
        ys, xs = np.nonzero(m)
        low = ys >= ys.max() - 2
        out.append((mid, np.array([xs[low].mean(), ys[low].mean()]), float(ys.max() - ys.min() + 1)))
    return out


def _read(path) -> dict[str, list]:
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class

    out: dict[str, list] = {}
    for topic, msgtype, _t, raw in read_raw(path):
        out.setdefault(topic.lstrip('/'), []).append(deserialize_message(raw, ros_message_class(msgtype)))
    return out


def evaluate(name: str, source: Path, labels: Labels, *, masks=None, background=None, workdir: Path) -> SeqResult:
    """Import, process and score one sequence."""
    from gait_bringup.import_footage import import_footage
    from gait_bringup.process import process_bag
    from gait_common.msgconv import mask_msg_to_bool

    in_bag, out_bag = workdir / f'{name}.in', workdir / f'{name}.out'
    imp = import_footage(source, in_bag, masks=masks, background=background, overwrite=True)
    summary, _ = process_bag(in_bag, out_bag, overwrite=True)
    inputs, outputs = _read(in_bag), _read(out_bag)
    mask_by_index = {i: mask_msg_to_bool(m) for i, m in enumerate(inputs[names.TOPIC_MASK])}
    kfs = [k.frame_index for k in outputs.get(names.TOPIC_KEY_FRAMES, [])]
    cycles = outputs.get(names.TOPIC_CYCLE, [])
    peaks = sorted({p for c in cycles for p in c.peak_frame_indices})
    res = SeqResult(name, imp.frames, imp.width, imp.height, labels, kfs, peaks,
                    footprints=outputs.get(names.TOPIC_FOOTPRINTS, []),
                    trajectory=[(c.frame_index, c.trajectory_y) for c in cycles if c.has_trajectory])
    res.lag = int(cycles[-1].lag_frames) if cycles else 0
    lo, hi = labels.first, labels.last
    for tol in (1, 2):
        res.scores[tol] = prf(*match_events(kfs, labels.frames, tol, lo=lo, hi=hi))
    refs = reference_contacts(mask_by_index, labels)
    for fp in res.footprints:
        if not refs:
            break
        mid, point, height = min(refs, key=lambda r: abs(r[0] - fp.peak_frame_index))
        if abs(mid - fp.peak_frame_index) > 4 or not (lo <= fp.peak_frame_index <= hi):
            continue
        res.fp_errors.append(float(np.hypot(fp.image_point.x - point[0], fp.image_point.y - point[1]) / height))
    rqis = [st.rqi for st in outputs.get(names.TOPIC_STATUS, []) if st.outcome == 0]
    res.fitted = len(rqis)
    res.rqi_mean = float(np.mean(rqis)) if rqis else math.nan
    n = max(summary.frames_in, 1)
    t = summary.stage_cpu_s
    if t is None:
        msg = 'process_bag returned a summary without per-stage CPU times'
        raise RuntimeError(msg)
    res.cpu_ms = {'tracker': 1000 * t.tracker / n, 'keyframes': 1000 * t.keyframes / n,
                  'fitter': 1000 * t.fitter / n}
    if imp.segment_ms_per_frame is not None:
        res.cpu_ms['segmenter'] = imp.segment_ms_per_frame
    return res


def plot(res: SeqResult, path: Path) -> None:
    """Trajectory (y up = body higher) with detected key frames (red), peaks (blue), labels (green)."""
    W, H, pad = 900, 320, 40
    img = np.full((H, W, 3), 255, np.uint8)
    if not res.trajectory:
        cv2.putText(img, f'{res.name}: no trajectory', (pad, H // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1)
        cv2.imwrite(str(path), img)
        return
    f = np.array([t[0] for t in res.trajectory], float)
    y = np.array([t[1] for t in res.trajectory], float)
    n = max(res.frames - 1, 1)
    y0, y1 = float(np.min(y)), float(np.max(y))
    span = max(y1 - y0, 1e-6)

    def px(frame, val):
        return int(pad + (W - 2 * pad) * frame / n), int(pad + (H - 2 * pad) * (val - y0) / span)

    cv2.rectangle(img, px(res.labels.first, y0), px(res.labels.last, y1), (235, 235, 235), -1)
    for fr in res.labels.frames:
        x = px(fr, y0)[0]
        cv2.line(img, (x, pad - 10), (x, H - pad + 10), (0, 170, 0), 2)
    pts = np.array([px(a, b) for a, b in zip(f, y, strict=True)], np.int32)
    cv2.polylines(img, [pts], False, (60, 60, 60), 1, cv2.LINE_AA)
    traj = dict(zip(f.astype(int).tolist(), y.tolist(), strict=True))
    for fr in res.key_frames:
        if fr in traj:
            cv2.circle(img, px(fr, traj[fr]), 5, (0, 0, 220), -1)
    for fr in res.peaks:
        if fr in traj:
            cv2.circle(img, px(fr, traj[fr]), 5, (220, 80, 0), -1)
    f1 = res.scores.get(2, (math.nan,) * 3)[2]
    cv2.putText(img, f'{res.name}: head/shoulder trajectory (image y, down = lower body); F1(+-2) = {f1:.2f}',
                (pad, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, 'red: key frames found  blue: peaks  green: labelled double support  grey band: person fully in view',
                (pad, H - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, 'frame', (W - pad - 40, H - pad + 25), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


def sequences(data: Path) -> list[tuple[str, dict]]:
    seqs = []
    casia = data / 'casia_b_090'
    for walk in CASIA_WALKS:
        video = casia / f'001-{walk}-090.avi'
        lab = LABELS / f'casia_001-{walk}-090.txt'
        if video.exists() and lab.exists():
            seqs.append((f'casia_001-{walk}', {'source': video, 'labels': read_labels(lab),
                                                'background': casia / '001-bkgrd-090.avi'}))
    lucia = data / 'davis_lucia'
    if (lucia / 'JPEGImages').is_dir() and (LABELS / 'davis_lucia.txt').exists():
        seqs.append(('davis_lucia', {'source': lucia / 'JPEGImages', 'labels': read_labels(LABELS / 'davis_lucia.txt'),
                                     'masks': lucia / 'Annotations'}))
    return seqs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench_keyframes', description=__doc__.splitlines()[0])
    ap.add_argument('--out', default=str(ROOT / 'docs'), help='where keyframes.md and bench/*.png go')
    ap.add_argument('--only', nargs='*', help='sequence names to run (default: all available)')
    ap.add_argument('--data', default=None, help='real walking data, read only (default: $GAIT_DATA, else ../shared/data)')
    args = ap.parse_args(argv)
    data = data_root(args.data)
    seqs = sequences(data)
    if args.only:
        seqs = [s for s in seqs if s[0] in args.only]
    if not seqs:
        print(f'bench_keyframes: no data found under {data}; nothing to measure', file=sys.stderr)
        return 1
    out = Path(args.out)
    (out / 'bench').mkdir(parents=True, exist_ok=True)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, spec in seqs:
            res = evaluate(name, spec['source'], spec['labels'], masks=spec.get('masks'),
                           background=spec.get('background'), workdir=Path(tmp))
            plot(res, out / 'bench' / f'keyframes_{name}.png')
            results.append(res)
            p1, r1, f1 = res.scores[1]
            p2, r2, f2 = res.scores[2]
            fe = np.mean(res.fp_errors) if res.fp_errors else math.nan
            print(f'{name:18s} F1(+-1) {f1:.2f}  F1(+-2) {f2:.2f}  footprint err {100 * fe:.1f} % of height '
                  f'({len(res.fp_errors)})  RQI {res.rqi_mean:.3f} ({res.fitted} fitted)  found {res.key_frames}  labels {res.labels.frames}')
    write_report(results, out / 'keyframes.md')
    return 0


def write_report(results: list[SeqResult], path: Path) -> None:
    import platform

    lines = ['# Key frames and footprints on real walks', '',
             'Written by `python -m gait_eval.bench_keyframes` (see its docstring for the method);',
             'labels: `docs/labels/` (hand-checked double-support frames).',
             f'Machine: {platform.machine()}, {platform.processor() or "cpu"}, Python {platform.python_version()}.', '',
             'Columns: labels within the confirmation lag of the end of the video cannot be confirmed by an',
             'online detector (the stream ends first); they count as misses. CPU times are per frame.', '',
             '| sequence | frames | labelled (too close to the end) | found in view | P/R/F1 +-1 | P/R/F1 +-2 |'
             ' footprint error (% of height) | fitted | mean RQI | tracker ms | keyframes ms | fitter ms | segmenter ms |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in results:
        lo, hi = r.labels.first, r.labels.last
        found = [k for k in r.key_frames if lo <= k <= hi]
        s1 = '/'.join(f'{v:.2f}' for v in r.scores[1])
        s2 = '/'.join(f'{v:.2f}' for v in r.scores[2])
        fe = f'{100 * np.mean(r.fp_errors):.1f} (max {100 * np.max(r.fp_errors):.1f}, n={len(r.fp_errors)})' \
            if r.fp_errors else 'n/a'
        seg = f'{r.cpu_ms["segmenter"]:.1f}' if 'segmenter' in r.cpu_ms else '-'
        late = sum(1 for t in r.labels.frames if t > r.frames - 1 - r.lag)
        lines.append(f'| {r.name} | {r.frames} ({r.width}x{r.height}) | {len(r.labels.frames)} ({late}) | {len(found)} | {s1} | '
                     f'{s2} | {fe} | {r.fitted} | {r.rqi_mean:.3f} | {r.cpu_ms["tracker"]:.1f} | {r.cpu_ms["keyframes"]:.1f} | '
                     f'{r.cpu_ms["fitter"]:.1f} | {seg} |')
    casia = [r.rqi_mean for r in results if r.name.startswith('casia') and math.isfinite(r.rqi_mean)]
    if casia:
        lines += ['', f'Mean RQI of the fitted model over the {len(casia)} CASIA-B walks: **{np.mean(casia):.3f}** '
                  '(target >= 0.70), from the same `process` runs (offline defaults). Frames where the '
                  'person is only partly in view are fitted and counted too; frames without a person are not.']
    lines += ['', 'Plots: ' + ', '.join(f'[{r.name}](bench/keyframes_{r.name}.png)' for r in results), '']
    path.write_text('\n'.join(lines))


if __name__ == '__main__':
    sys.exit(main())
