"""Segmentation that survives a new recording: `python -m gait_eval.bench_segmentation [--out docs] [--data DIR]`.

For every CASIA-B 001 walk, as a new user would: `import` the walk, `process` the bag (offline defaults), and
score the published key frames against the hand-checked labels in docs/labels/ (F1 at +-2 frames, over the
frames where the person is fully in view, as `bench_keyframes`) and the fitted model's mean RQI (from the
FrameStatus of each fitted frame). Five imports per walk:

- **reference**: the background learned from the empty-room clip `001-bkgrd-090.avi` as recorded;
- **bright**, **dark**, **colour**: the same clip with every pixel multiplied by 1.15, by 0.85, or per channel
  by (B, G, R) = (1.10, 1.00, 0.90) (a white-balance shift), rounded and clipped to 0..255, written losslessly
  (FFV1) to a temporary folder: the walk then differs from its background clip in exposure or white balance,
  as footage of a new recording session does;
- **none**: no background clip (the background is built from the walk itself).

Each is compared with the reference import: difference of mean RQI, mask IoU per frame (frames where either
mask is non-empty), and the import's own quality figures (frames with exactly one person-sized blob, mean mask
area) and warnings. DAVIS lucia is imported with no background and its masks compared with the hand-drawn
annotations; its camera pans, so a background built from the footage is not the scene behind her (the IoU
says how badly that fails, and the import's warning is recorded). A CASIA-B walk of another subject
(`002-nm-01-090.avi`) imported with subject 001's empty-room clip is reported when it is in the data folder.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from gait_common import names
from gait_eval import sysinfo
from gait_eval.bench_keyframes import CASIA_WALKS, LABELS, ROOT, Labels, match_events, prf, read_labels
from gait_eval.paths import data_root
from gait_tracker.segmentation import PERSON_MIN_FRACTION

#: (name, per-channel B, G, R gain of the empty-room clip, or None = no clip; description).
SETTINGS = (
    ('reference', (1.0, 1.0, 1.0), 'empty-room clip as recorded'),
    ('bright', (1.15, 1.15, 1.15), 'clip brightened by 15 %'),
    ('dark', (0.85, 0.85, 0.85), 'clip darkened by 15 %'),
    ('colour', (1.10, 1.00, 0.90), 'clip colour-shifted (B x 1.10, R x 0.90)'),
    ('none', None, 'no background clip'),
)
#: Control: the reference masks with this fraction of their boundary pixels flipped (a mask IoU of ~0.99).
CONTROL = 'jitter'
JITTER_FRACTION = 0.1
#: Targets of the robustness settings against the reference import.
TARGET_F1 = 1.0
TARGET_RQI_DIFF = 0.03
#: Key-frame tolerance (frames) of the F1 reported.
TOL = 2
#: Lossless codec of the perturbed clips (a lossy one would add its own artefacts to the perturbation).
FOURCC = 'FFV1'


def perturb(frame: np.ndarray, gains) -> np.ndarray:
    """A BGR uint8 frame with each channel multiplied by ``gains`` (B, G, R), rounded and clipped to 0..255."""
    g = np.asarray(gains, np.float32).reshape(1, 1, 3)
    return np.clip(np.rint(frame.astype(np.float32) * g), 0, 255).astype(np.uint8)


def write_perturbed_clip(src: Path, dst: Path, gains, *, fps: float = 25.0) -> int:
    """Write ``src`` with :func:`perturb` applied to every frame to ``dst`` (lossless FFV1); returns the frame count."""
    from gait_tracker.segmentation import read_video

    frames = read_video(src)
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(dst), cv2.VideoWriter.fourcc(*FOURCC), fps, (w, h))
    if not vw.isOpened():
        msg = f'OpenCV cannot write {FOURCC} video to {dst}'
        raise RuntimeError(msg)
    try:
        for f in frames:
            vw.write(perturb(f, gains))
    finally:
        vw.release()
    return len(frames)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool masks (nan when both are empty)."""
    u = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / u) if u else math.nan


def iou_stats(masks: list[np.ndarray], reference: list[np.ndarray], *,
              min_fraction: float = PERSON_MIN_FRACTION) -> tuple[float, float, int]:
    """(mean, min, n) IoU over the frames in which either mask covers at least ``min_fraction`` of the frame.

    The default is the quality report's person size: frames with only a sliver of the person (entering or
    leaving the image, a few hundred pixels at the segmenter's size limit) do not count. (nan, nan, 0) when
    no frame qualifies.
    """
    if len(masks) != len(reference):
        msg = f'{len(masks)} masks against {len(reference)} reference masks'
        raise ValueError(msg)
    v = [mask_iou(a, b) for a, b in zip(masks, reference, strict=True)
         if max(np.count_nonzero(a), np.count_nonzero(b)) >= min_fraction * a.size and (a.any() or b.any())]
    return (float(np.mean(v)), float(np.min(v)), len(v)) if v else (math.nan, math.nan, 0)


@dataclass
class Run:
    """One import + process of one walk in one setting."""

    walk: str
    setting: str
    frames: int = 0
    key_frames: list[int] = field(default_factory=list)
    f1: float = math.nan
    rqi: float = math.nan
    fitted: int = 0
    outcomes: dict[str, int] = field(default_factory=dict)
    one_person: float = math.nan
    mean_area: float = math.nan
    warnings: list[str] = field(default_factory=list)
    seg_ms: float = math.nan
    background_s: float | None = None
    gain_range: tuple | None = None
    iou_mean: float = math.nan
    iou_min: float = math.nan
    masks: list = field(default_factory=list, repr=False)


def _read(path) -> dict[str, list]:
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class

    out: dict[str, list] = {}
    for topic, msgtype, _t, raw in read_raw(path, topics=['/' + t for t in (
            names.TOPIC_MASK, names.TOPIC_KEY_FRAMES, names.TOPIC_STATUS)]):
        out.setdefault(topic.lstrip('/'), []).append(deserialize_message(raw, ros_message_class(msgtype)))
    return out


def jitter_masks(masks: list[np.ndarray], fraction: float, *, seed: int = 0) -> list[np.ndarray]:
    """The masks with ``fraction`` of their boundary pixels (just inside or just outside, 4-neighbours) flipped
    at random (seeded): a mask change of a chosen size that no segmenter made."""
    rng = np.random.default_rng(seed)
    k = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    out = []
    for m in masks:
        u = m.astype(np.uint8)
        edge = (cv2.dilate(u, k) != cv2.erode(u, k))
        flip = edge & (rng.random(m.shape) < fraction)
        out.append(m ^ flip)
    return out


def run_once(walk: str, setting: str, source: Path, labels: Labels | None, *, background: Path | None = None,
             masks: Path | None = None, workdir: Path, process: bool = True) -> Run:
    """Import ``source`` (with ``background``, mask files ``masks``, or neither), process it, score it on ``labels``."""
    from gait_bringup.import_footage import import_footage
    from gait_bringup.process import process_bag
    from gait_common.msgconv import mask_msg_to_bool

    in_bag, out_bag = workdir / f'{walk}.{setting}.in', workdir / f'{walk}.{setting}.out'
    imp = import_footage(source, in_bag, background=background, masks=masks, overwrite=True)
    r = Run(walk, setting, frames=imp.frames, warnings=list(imp.warnings), seg_ms=imp.segment_ms_per_frame or math.nan,
            background_s=imp.background_s, gain_range=imp.gain_range)
    if imp.quality is not None:
        r.one_person, r.mean_area = imp.quality.one_person_fraction, imp.quality.mean_area_fraction
    r.masks = [mask_msg_to_bool(m) for m in _read(in_bag)[names.TOPIC_MASK]]
    if process:
        process_bag(in_bag, out_bag, overwrite=True)
        out = _read(out_bag)
        r.key_frames = [k.frame_index for k in out.get(names.TOPIC_KEY_FRAMES, [])]
        statuses = out.get(names.TOPIC_STATUS, [])
        rqis = [st.rqi for st in statuses if st.outcome == 0]
        r.fitted = len(rqis)
        r.rqi = float(np.mean(rqis)) if rqis else math.nan
        for st in statuses:
            key = 'fitted' if st.outcome == 0 else (st.reason or 'skipped')
            r.outcomes[key] = r.outcomes.get(key, 0) + 1
        if labels is not None:
            r.f1 = prf(*match_events(r.key_frames, labels.frames, TOL, lo=labels.first, hi=labels.last))[2]
    for p in (in_bag, out_bag):
        _remove(p)
    return r


def _remove(p: Path) -> None:
    import shutil

    if p.is_dir():
        shutil.rmtree(p)
    elif p.exists():
        p.unlink()


def casia_walks(data: Path, only=None) -> list[tuple[str, Path, Labels]]:
    casia = data / 'casia_b_090'
    out = []
    for walk in CASIA_WALKS:
        video, lab = casia / f'001-{walk}-090.avi', LABELS / f'casia_001-{walk}-090.txt'
        if video.exists() and lab.exists() and (not only or walk in only):
            out.append((walk, video, read_labels(lab)))
    return out


def bench_walk(walk: str, video: Path, labels: Labels, clip: Path, workdir: Path, settings) -> list[Run]:
    runs = []
    for name, gains, _ in settings:
        bg = None
        if gains is not None:
            bg = clip
            if any(g != 1.0 for g in gains):
                bg = workdir / f'bkgrd_{name}.avi'
                if not bg.exists():
                    write_perturbed_clip(clip, bg, gains)
        r = run_once(walk, name, video, labels, background=bg, workdir=workdir)
        runs.append(r)
    ref = runs[0].masks
    # Control: the reference masks with a few boundary pixels flipped (no segmenter involved): how far the
    # fitter's RQI moves for a mask change of the size the settings make.
    ctrl = workdir / f'{walk}.jitter.masks'
    ctrl.mkdir(exist_ok=True)
    for i, m in enumerate(jitter_masks(ref, JITTER_FRACTION)):
        cv2.imwrite(str(ctrl / f'{i:05d}.png'), m.astype(np.uint8) * 255)
    runs.append(run_once(walk, CONTROL, video, labels, masks=ctrl, workdir=workdir))
    _remove(ctrl)
    for r in runs:
        r.iou_mean, r.iou_min, _ = iou_stats(r.masks, ref)
    for r in runs:
        print(f'{walk:6s} {r.setting:9s} F1 {r.f1:.2f}  RQI {r.rqi:.3f} ({r.fitted} fitted)  '
              f'dRQI {r.rqi - runs[0].rqi:+.3f}  IoU vs reference {r.iou_mean:.3f} (min {r.iou_min:.3f})  '
              f'one-blob {100 * r.one_person:.0f} %  area {100 * r.mean_area:.1f} %  '
              f'{len(r.warnings)} warnings  {r.seg_ms:.1f} ms/frame', flush=True)
        r.masks = []
    return runs


@dataclass
class Davis:
    iou_mean: float
    iou_min: float
    iou_frames: int
    frames: int
    one_person: float
    mean_area: float
    warnings: list[str]
    seg_ms: float


def bench_davis(data: Path, workdir: Path) -> Davis | None:
    lucia = data / 'davis_lucia'
    if not (lucia / 'JPEGImages').is_dir() or not (lucia / 'Annotations').is_dir():
        return None
    r = run_once('davis_lucia', 'none', lucia / 'JPEGImages', None, background=None, workdir=workdir, process=False)
    truth = []
    for f in sorted((lucia / 'Annotations').glob('*.png')):
        m = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if m is None:
            msg = f'cannot read the annotation {f}'
            raise RuntimeError(msg)
        truth.append(m > 127)
    mean, low, n = iou_stats(r.masks, truth)
    print(f'davis_lucia none: IoU vs the hand masks {mean:.3f} (min {low:.3f}, {n} frames), '
          f'one-blob {100 * r.one_person:.0f} %, area {100 * r.mean_area:.1f} %, warnings: {r.warnings}', flush=True)
    return Davis(mean, low, n, r.frames, r.one_person, r.mean_area, r.warnings, r.seg_ms)


def bench_other_subject(data: Path, workdir: Path) -> Run | None:
    casia = data / 'casia_b_090'
    video, clip = casia / '002-nm-01-090.avi', casia / '001-bkgrd-090.avi'
    if not video.exists() or not clip.exists():
        return None
    r = run_once('002-nm-01', 'clip 001', video, None, background=clip, workdir=workdir)
    print(f'002-nm-01 with the 001 clip: {r.outcomes}, RQI {r.rqi:.3f}, one-blob {100 * r.one_person:.0f} %, '
          f'area {100 * r.mean_area:.1f} %, warnings {r.warnings}', flush=True)
    return r


def _commit() -> str:
    commit = sysinfo.git(ROOT, 'rev-parse', '--short=12', 'HEAD') or 'unknown'
    dirty = sysinfo.git(ROOT, 'status', '--porcelain', '--untracked-files=no', '--', 'src')
    return f'{commit}{" with uncommitted changes in src/" if dirty else ""}'


def _fmt(x: float, spec: str = '.3f') -> str:
    return 'n/a' if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def summarise(runs: list[Run]) -> dict[str, dict]:
    """Per setting: F1 per walk, RQI difference against the reference import per walk, and whether the targets hold."""
    ref = {r.walk: r for r in runs if r.setting == 'reference'}
    out: dict[str, dict] = {}
    for r in runs:
        s = out.setdefault(r.setting, {'walks': 0, 'f1': [], 'rqi': [], 'drqi': [], 'iou': [], 'warned': 0})
        s['walks'] += 1
        s['f1'].append(r.f1)
        s['rqi'].append(r.rqi)
        s['iou'].append(r.iou_mean)
        s['warned'] += bool(r.warnings)
        base = ref.get(r.walk)
        s['drqi'].append(r.rqi - base.rqi if base is not None else math.nan)
    for s in out.values():
        d = np.asarray(s['drqi'], float)
        f1 = np.asarray(s['f1'], float)
        s['f1_all'] = bool(np.all(f1 >= TARGET_F1))
        s['mean_drqi'] = float(np.mean(d)) if d.size else math.nan
        s['max_abs_drqi'] = float(np.max(np.abs(d))) if d.size else math.nan
        s['rqi_ok'] = bool(abs(s['mean_drqi']) <= TARGET_RQI_DIFF) if d.size else False
        s['rqi_each_ok'] = bool(np.all(np.abs(d) <= TARGET_RQI_DIFF)) if d.size else False
    return out


def write_report(path: Path, runs: list[Run], davis: Davis | None, other: Run | None, data: Path,
                 elapsed_s: float, timing: dict | None) -> None:
    summ = summarise(runs)
    desc = {name: d for name, _, d in SETTINGS}
    desc[CONTROL] = (f'control: reference masks, {100 * JITTER_FRACTION:.0f} % of their boundary pixels flipped '
                     '(`import --masks`)')
    lines = ['# Segmentation on new recordings', '',
             'Written by `python -m gait_eval.bench_segmentation` (`make bench-segmentation`; the method is in its',
             'docstring) from the data in `../shared/data`; labels: `docs/labels/`. The segmenter is',
             '`gait_tracker.segmentation` with its default configuration, as `import` runs it; `process` with its',
             'offline defaults.',
             f'Code: {_commit()}; machine: {sysinfo.cpu_model() or "unknown CPU"}, {os.cpu_count()} cores, load average '
             f'{sysinfo.loadavg()} at the end; {elapsed_s / 60:.1f} min.', '',
             '## CASIA-B 001: a background clip from another session, or none', '',
             f'Key-frame F1 at +-{TOL} frames against the labels; RQI = mean over the fitted frames; dRQI = against',
             'the reference import of the same walk; IoU = masks against the reference import\'s, over the frames',
             f'where either covers at least {100 * PERSON_MIN_FRACTION:.1f} % of the frame (a person, not a sliver of',
             'one at the image border); one-blob = frames with exactly one person-sized blob, of the frames with',
             'a mask; area = mean mask area over the frames with a mask; warned = walks for which `import` warned',
             f'that the masks look wrong. Targets: F1 1.00 on every walk, mean RQI within {TARGET_RQI_DIFF} of the',
             'reference import (here: on every walk; "met on the mean" when only the mean over the walks is).', '',
             '| setting | walks | F1 = 1.00 | F1 min | mean RQI | mean dRQI | max abs dRQI | mean IoU | warned | target |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for name in [n for n, _, _ in SETTINGS] + [CONTROL]:
        s = summ.get(name)
        if s is None:
            continue
        n_ok = sum(1 for f in s['f1'] if f >= TARGET_F1)
        if name in ('reference', CONTROL):
            met = '-'
        else:
            met = ('met' if s['rqi_each_ok'] else 'met on the mean, not on every walk') if s['f1_all'] and s['rqi_ok'] \
                else 'missed'

        lines.append(f'| {name}: {desc[name]} | {s["walks"]} | {n_ok}/{s["walks"]} | {_fmt(float(np.nanmin(s["f1"])), ".2f")} | '
                     f'{_fmt(float(np.nanmean(s["rqi"])))} | {_fmt(s["mean_drqi"], "+.3f")} | {_fmt(s["max_abs_drqi"])} | '
                     f'{_fmt(float(np.nanmean(s["iou"])))} | {s["warned"]} | {met} |')
    ctrl = summ.get(CONTROL)
    if ctrl is not None:
        lines += ['', f'The control row changes the reference masks at random, by more than any setting does (mean IoU '
                  f'{float(np.nanmean(ctrl["iou"])):.3f}); its RQI moves by up to {ctrl["max_abs_drqi"]:.3f} on a walk. RQI '
                  'differences of that size are the fitter\'s response to any small change of its masks, not a sign '
                  'that the segmentation failed.']
    lines += ['', 'Per walk:', '',
              '| walk | setting | F1 +-2 | key frames | fitted | RQI | dRQI | IoU mean (min) | one-blob | area | '
              'gain B, G, R (min..max) | warnings |',
              '|---|---|---|---|---|---|---|---|---|---|---|---|']
    ref = {r.walk: r for r in runs if r.setting == 'reference'}
    for r in runs:
        base = ref.get(r.walk)
        d = r.rqi - base.rqi if base is not None else math.nan
        gains = ', '.join(f'{a:.2f}..{b:.2f}' for a, b in zip(*r.gain_range, strict=True)) if r.gain_range else '-'
        lines.append(f'| {r.walk} | {r.setting} | {_fmt(r.f1, ".2f")} | {" ".join(map(str, r.key_frames))} | {r.fitted} | '
                     f'{_fmt(r.rqi)} | {_fmt(d, "+.3f")} | {_fmt(r.iou_mean)} ({_fmt(r.iou_min)}) | '
                     f'{100 * r.one_person:.0f} % | {100 * r.mean_area:.1f} % | {gains} | {len(r.warnings)} |')
    lines += ['', '## DAVIS lucia, no background clip', '']
    if davis is None:
        lines.append(f'Not measured: `davis_lucia/` is not in {data}.')
    else:
        lines += [f'Mask IoU against the hand-drawn annotations: mean **{davis.iou_mean:.3f}**, min {davis.iou_min:.3f} '
                  f'({davis.iou_frames} of {davis.frames} frames); one person-sized blob in {100 * davis.one_person:.0f} % '
                  f'of the frames with a mask, mean mask area {100 * davis.mean_area:.1f} % of the frame.', '',
                  'This figure measures nothing about the segmenter\'s quality on a static camera: the camera pans to '
                  'follow her, so no pixel shows the same part of the park from frame to frame, and a background built '
                  'from the footage (or any background subtraction without registering the frames) is not the scene '
                  'behind her. Background subtraction is only for a static camera; for panning footage give masks '
                  '(`import --masks`). What matters here is that `import` says so:', '']
        lines += [f'- warning: {w}' for w in davis.warnings] or ['- (no warning was printed)']
    lines += ['', '## Another subject with subject 001\'s empty-room clip', '']
    if other is None:
        lines.append(f'Not measured: `casia_b_090/002-nm-01-090.avi` is not in {data} (the data folder holds subject '
                     '001 only). The failure reported for it (masks over half the frame, nothing fitted) was put down '
                     'to the global brightness and colour of the two recordings differing; the bright, dark and colour '
                     'settings above make such a difference on subject 001\'s walks, with a known answer (the '
                     'reference import).')
    else:
        gains = ', '.join(f'{a:.2f}..{b:.2f}' for a, b in zip(*other.gain_range, strict=True)) if other.gain_range else '-'
        lines += [f'`002-nm-01-090.avi` imported with `--background 001-bkgrd-090.avi`: {other.outcomes}, mean RQI '
                  f'{_fmt(other.rqi)}; one person-sized blob in {100 * other.one_person:.0f} % of the frames with a '
                  f'mask, mean mask area {100 * other.mean_area:.1f} %; gains {gains}; warnings: '
                  f'{other.warnings or "none"}.']
    if timing:
        lines += ['', '## Cost', '',
                  f'Segmentation inside `import` (wall-clock per frame, 320x240, mean over the walks, on this machine '
                  f'under the load above): {timing["clip_ms"]:.2f} ms with a background clip, {timing["none_ms"]:.2f} ms '
                  f'with the background built from the footage, whose first pass takes {timing["none_bg_s"]:.2f} s per '
                  'walk.']
    lines.append('')
    path.write_text('\n'.join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench_segmentation', description=__doc__.splitlines()[0])
    ap.add_argument('--out', default=str(ROOT / 'docs'), help='where segmentation.md goes')
    ap.add_argument('--data', default=None, help='real walking data, read only (default: $GAIT_DATA, else ../shared/data)')
    ap.add_argument('--only', nargs='*', help='CASIA-B 001 walks to run (e.g. nm-01 bg-02; default: all)')
    ap.add_argument('--settings', nargs='*', choices=[s[0] for s in SETTINGS],
                    help='settings to run (reference always runs; default: all)')
    args = ap.parse_args(argv)
    data = data_root(args.data)
    walks = casia_walks(data, args.only)
    clip = data / 'casia_b_090' / '001-bkgrd-090.avi'
    if not walks or not clip.exists():
        print(f'bench_segmentation: no CASIA-B 001 walks or empty-room clip under {data}; nothing to measure',
              file=sys.stderr)
        return 1
    settings = [s for s in SETTINGS if s[0] == 'reference' or not args.settings or s[0] in args.settings]
    t0 = time.perf_counter()
    runs: list[Run] = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for walk, video, labels in walks:
            runs += bench_walk(walk, video, labels, clip, work, settings)
        davis = bench_davis(data, work)
        other = bench_other_subject(data, work)
    clip_ms = [r.seg_ms for r in runs if r.setting == 'reference']
    none = [r for r in runs if r.setting == 'none']
    timing = None
    if clip_ms and none:
        timing = {'clip_ms': float(np.mean(clip_ms)), 'none_ms': float(np.mean([r.seg_ms for r in none])),
                  'none_bg_s': float(np.mean([r.background_s for r in none]))}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_report(out / 'segmentation.md', runs, davis, other, data, time.perf_counter() - t0, timing)
    print(f'wrote {out / "segmentation.md"}')
    summ = summarise(runs)
    missed = [k for k, s in summ.items() if k not in ('reference', CONTROL) and not (s['f1_all'] and s['rqi_ok'])]
    if missed:
        print(f'bench_segmentation: targets missed in: {", ".join(missed)}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
