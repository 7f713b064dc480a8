"""`make bench`: the pipeline measured offline and live, against its baselines, in one run.

    python -m gait_eval.bench [--quick] [--out docs] [--work out/bench] [--data ../shared/data]

Writes ``OUT/benchmarks.md`` (tables, machine, versions, targets as ratios) and ``OUT/bench/*.png``;
intermediate bags, frames, logs and the raw numbers (``results.json``) go to ``WORK``. Nothing is
hard-coded: every figure in the report is measured by this run, on this machine.

What runs, in order (``--quick``: fewer and shorter inputs, for development):

1. Inputs: the bundled bag (``bags/default``), the same bag repeated end to end (4x, 16x the frames),
   upscaled (640x480; 1280x720 = 3x and padded left/right by edge replication, intrinsics adjusted, the
   ground truth kept), CASIA-B 001 nm-01 and DAVIS lucia imported with ``gait_bringup.import_footage``
   (when ``--data`` has them), and a rendered 720x480 rgb8 bag at 30 fps for the live chain.
2. Offline: ``process_bag`` on each input in a fresh process (so peak RSS is per run), key-frame mode,
   and per-frame mode on some; CPU per stage from ``RunSummary.stage_cpu_s``.
3. MediaPipe Pose (``src/gait_eval/gait_eval/bench_mediapipe.py`` in ``.bench-venv``) on the same frames, exported as PNG.
4. Live: the 720x480 bag through the three node processes at 30 fps and unpaced, and the same through
   do-nothing relays (``gait_eval.relay``, ``gait_eval.bench_live``).
5. Plots (``src/gait_eval/gait_eval/bench_plots.py`` in ``.bench-venv``: matplotlib) and the overlay strip (OpenCV).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import re
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gait_common import names
from gait_eval import sysinfo
from gait_eval.paths import data_root, workspace_root

#: Sagittal joints compared with MediaPipe and the ground truth, JointState indices.
HIP_KNEE = {'l_p_hip': 4, 'r_p_hip': 5, 'l_knee': 6, 'r_knee': 7}
#: Left/right swap of the 8 limb angles (JointState[4:]).
SWAP8 = [1, 0, 3, 2, 5, 4, 7, 6]
#: MediaPipe Pose landmark indices.
MP = {'l_shoulder': 11, 'r_shoulder': 12, 'l_hip': 23, 'r_hip': 24, 'l_knee': 25, 'r_knee': 26,
      'l_ankle': 27, 'r_ankle': 28, 'nose': 0, 'l_ear': 7, 'r_ear': 8}
#: Key frames closer than this to the truth count as found (frames).
KEY_FRAME_TOL = 2
#: The plots this bench writes into OUT/bench/ (besides joint_curves_*.png).
OWN_PLOTS = ('trajectory_keyframes.png', 'rqi.png', 'latency_hist.png', 'latency_timeline.png', 'scaling.png',
             'overlay_strip.png')


ROOT = workspace_root()


@dataclass(frozen=True)
class Plan:
    """What a bench run measures."""

    quick: bool
    #: Frames of the bundled bag used as the 1x sequence (None: all of it).
    base_frames: int | None
    lengths: tuple[int, ...]
    sizes: tuple[tuple[int, int], ...]
    live_frames: int
    per_frame: tuple[str, ...]
    live_offline: bool
    #: Rounds of the offline runs and the MediaPipe pass, interleaved (offline, MediaPipe, offline, ...); each
    #: figure is that of its least-disturbed round (lowest CPU; MediaPipe: highest fps). The shared host's
    #: speed drifts by up to 1.5x within minutes, so one round can favour either side of a ratio.
    rounds: int = 1
    #: Frames of the longer 720x480 walk offered to the chain open loop at ``SUSTAINED_RATE`` times real time (0:
    #: no such run), for a sustained rate that the first key frame's hold and burst do not dominate.
    sustained_frames: int = 0


#: Rate (x the bag's 30 fps) at which the sustained run offers its frames, open loop.
SUSTAINED_RATE = 3.0
#: Runs of the sustained case.
SUSTAINED_RUNS = 3
#: The unpaced chain run's flow control (``play --max-ahead``): images published ahead of the tracker's answers.
#: Its open-loop twin (every image at once, the ``burst`` role) is reported beside it.
MAX_AHEAD = 4

FULL = Plan(False, None, (1, 4, 16), ((640, 480), (1280, 720)), 150, ('bundled', 'casia', 'davis'), True, 2, 600)
QUICK = Plan(True, 40, (1, 3), ((1280, 720),), 60, ('bundled',), False, 1)


class Log:
    """Progress on stderr, with the elapsed time, and the time of each section."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.sections: list[tuple[str, float]] = []
        self._cur: tuple[str, float] | None = None

    def __call__(self, msg: str) -> None:
        print(f'[bench {time.monotonic() - self.t0:7.1f} s] {msg}', file=sys.stderr, flush=True)

    def section(self, name: str) -> None:
        now = time.monotonic()
        if self._cur is not None:
            self.sections.append((self._cur[0], now - self._cur[1]))
        self._cur = (name, now) if name else None
        if name:
            self(f'== {name}')

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self.t0


# ------------------------------------------------------------------------------------------------------
# Machine and versions
# ------------------------------------------------------------------------------------------------------
def _dist_version(*names_: str) -> str:
    from importlib import metadata

    for n in names_:
        try:
            return metadata.version(n)
        except metadata.PackageNotFoundError:
            continue
    return 'not installed'


def _git(*args: str) -> str:
    return sysinfo.git(ROOT, *args)


def machine_info() -> dict:
    import cv2

    cpu = sysinfo.cpu_model()
    mem = ''
    try:
        for line in Path('/proc/meminfo').read_text().splitlines():
            if line.startswith('MemTotal'):
                mem = f'{int(line.split()[1]) / 1024 / 1024:.1f} GiB'
    except OSError:
        pass
    commit = _git('rev-parse', 'HEAD')
    dirty = bool(_git('status', '--porcelain', '--untracked-files=no'))
    return {
        'date': time.strftime('%Y-%m-%d %H:%M:%S %Z'),
        'platform': platform.platform(),
        'cpu': cpu or platform.processor() or 'unknown',
        'cpu_count': os.cpu_count(),
        'memory': mem,
        'python': platform.python_version(),
        'numpy': np.__version__,
        'cv2': cv2.__version__,
        'rclpy': _dist_version('ros-rclpy', 'ros-jazzy-rclpy', 'rclpy'),
        'fastdds': _dist_version('ros-fastrtps', 'fastrtps'),
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'rmw_version': _dist_version('ros-rmw-fastrtps-cpp', 'ros-jazzy-rmw-fastrtps-cpp'),
        'rosbags': _dist_version('rosbags'),
        'git_commit': (commit[:12] + (' (uncommitted changes)' if dirty else '')) if commit else 'unknown',
        'loadavg_start': sysinfo.loadavg(),
    }


# ------------------------------------------------------------------------------------------------------
# Bags in and out
# ------------------------------------------------------------------------------------------------------
def stamp_ns(msg) -> int:
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def read_topics(path, topics) -> dict[str, list]:
    """topic (no leading slash) -> deserialised rclpy messages, in file order."""
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class

    out: dict[str, list] = {t.lstrip('/'): [] for t in topics}
    for topic, msgtype, _t, raw in read_raw(path, topics=list(topics)):
        out[topic.lstrip('/')].append(deserialize_message(raw, ros_message_class(msgtype)))
    return out


def derive_bag(src, dst, *, max_frames: int | None = None, size: tuple[int, int] | None = None) -> dict:
    """A bag made from ``src``: its first ``max_frames`` frames, scaled uniformly to fit ``size`` and padded
    to it (edge pixels replicated; masks padded with 0; camera_info and ground-truth image points adjusted).
    """
    import cv2
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import BagWriter, cdr_stamp_ns, read_raw, ros_message_class
    from gait_common.msgconv import fill_image_msg, image_msg_to_array, mask_msg_to_bool

    per_frame = {names.TOPIC_IMAGE, names.TOPIC_MASK, names.TOPIC_CAMERA_INFO, names.TOPIC_GT_JOINT_STATES}
    stamps, first = [], None
    for _topic, msgtype, _t, raw in read_raw(src, topics=[names.TOPIC_IMAGE]):
        stamps.append(cdr_stamp_ns(raw))
        if first is None:
            first = deserialize_message(raw, ros_message_class(msgtype))
    if first is None:
        msg = f'{src} has no {names.TOPIC_IMAGE} messages'
        raise ValueError(msg)
    stamps.sort()
    if max_frames:
        stamps = stamps[:max_frames]
    n = len(stamps)
    keep = set(stamps)
    w0, h0 = int(first.width), int(first.height)
    if size is None:
        s, padx, pady, W, H = 1.0, 0, 0, w0, h0
    else:
        W, H = size
        s = min(W / w0, H / h0)
        padx, pady = (W - round(w0 * s)) // 2, (H - round(h0 * s)) // 2

    def resize(a: np.ndarray, interp: int, border: int) -> np.ndarray:
        a = cv2.resize(a, (round(w0 * s), round(h0 * s)), interpolation=interp)
        return cv2.copyMakeBorder(a, pady, H - a.shape[0] - pady, padx, W - a.shape[1] - padx, border, value=0)

    with BagWriter(dst, overwrite=True) as w:
        for topic, msgtype, t, raw in read_raw(src):
            tp = topic.lstrip('/')
            if tp in per_frame:
                if cdr_stamp_ns(raw) not in keep:
                    continue
                if size is None or tp == names.TOPIC_GT_JOINT_STATES:
                    w.write(tp, msgtype, t, raw)
                    continue
            m = deserialize_message(raw, ros_message_class(msgtype))
            if tp == names.TOPIC_GT_KEY_FRAMES:
                if m.frame_index >= n:
                    continue
            elif tp == names.TOPIC_GT_FOOTPRINTS:
                if m.peak_frame_index >= n:
                    continue
                m.last_frame_index = min(m.last_frame_index, n - 1)
                for p in (m.image_point, m.stabilised_point):
                    p.x, p.y = s * p.x + padx, s * p.y + pady
            elif tp == names.TOPIC_IMAGE:
                header = m.header
                fill_image_msg(m, resize(image_msg_to_array(m), cv2.INTER_LINEAR, cv2.BORDER_REPLICATE),
                               encoding='bgr8')
                m.header = header
            elif tp == names.TOPIC_MASK:
                header = m.header
                fill_image_msg(m, resize(mask_msg_to_bool(m).astype(np.uint8) * 255, cv2.INTER_NEAREST,
                                         cv2.BORDER_CONSTANT))
                m.header = header
            elif tp == names.TOPIC_CAMERA_INFO:
                k = list(m.k)
                k[0], k[2], k[4], k[5] = s * k[0], s * k[2] + padx, s * k[4], s * k[5] + pady
                m.k = k
                p = list(m.p)
                p[0], p[2], p[5], p[6] = s * p[0], s * p[2] + padx, s * p[5], s * p[6] + pady
                m.p = p
                m.width, m.height = W, H
            w.write_ros(tp, m, t)
    return {'frames': n, 'width': W, 'height': H, 'scale': s, 'pad': (padx, pady)}


def write_walk_bag(path, n_frames: int, *, band_m: float = 2.5, spec=None) -> list[int]:
    """The bundled bag's walker (``make_bag.BagSpec()``, or ``spec``) walking on for ``n_frames``, back and forth.

    One continuous synthetic walk (the first ``BagSpec().n_frames`` frames are the bundled bag's poses),
    folded into the view: at the key frame (double support) before the next footprint would land beyond
    ``band_m`` from the image centre, the scene is mirrored about the midpoint of the two planted feet,
    so the walker turns on the spot with both feet where they are and walks back. A mirrored pose is the
    pose with heading pi and left and right exchanged. Writes the inputs and the ground truth as
    ``write_bag`` does; returns the frames at which the walker turns.
    """
    from gait_common.camera import CameraModel
    from gait_sim.make_bag import BagSpec, write_walk
    from gait_sim.synthesis import fold_walk, synthesize_walk

    spec = spec or BagSpec()
    walk = functools.partial(synthesize_walk, fps=spec.fps, height_m=spec.height_m,
                             cadence_steps_per_min=spec.cadence_steps_per_min, kappa=spec.kappa,
                             knee_scale=spec.knee_scale, shoulder_scale=spec.shoulder_scale,
                             elbow_scale=spec.elbow_scale, direction=spec.direction, depth_y_m=spec.depth_y_m)
    start_x = walk(n_frames=spec.n_frames).poses[0, 0]
    folded, turns = fold_walk(walk(n_frames=n_frames, start_x_m=start_x), band_m)
    cam = CameraModel.default(spec.width, spec.height, height_m=spec.camera_height_m)
    write_walk(path, folded, cam, fps=spec.fps, seed=spec.seed, encoding=spec.encoding, overwrite=True)
    return turns


def export_frames(bag, out_dir: Path) -> int:
    """The bag's images as PNG files ``00000.png ...`` (BGR), for MediaPipe."""
    import shutil

    import cv2
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class
    from gait_common.msgconv import image_msg_to_array

    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    n = 0
    for _topic, msgtype, _t, raw in read_raw(bag, topics=[names.TOPIC_IMAGE]):
        img = image_msg_to_array(deserialize_message(raw, ros_message_class(msgtype)))
        cv2.imwrite(str(out_dir / f'{n:05d}.png'), img, [cv2.IMWRITE_PNG_COMPRESSION, 1])
        n += 1
    return n


# ------------------------------------------------------------------------------------------------------
# Inputs
# ------------------------------------------------------------------------------------------------------
@dataclass
class Input:
    name: str
    bag: Path
    title: str
    source: str
    width: int = 0
    height: int = 0
    frames: int = 0
    fps: float = 0.0
    encoding: str = ''
    has_gt: bool = False
    labels: Path | None = None
    segmenter_cpu_ms: float | None = None
    mediapipe: bool = True
    kind: str = 'sequence'  # 'sequence', 'length', 'size', 'live'
    factor: int = 1


def describe_bag(inp: Input) -> Input:
    msgs = read_topics(inp.bag, [names.TOPIC_IMAGE, names.TOPIC_GT_JOINT_STATES])
    imgs = msgs[names.TOPIC_IMAGE]
    inp.frames = len(imgs)
    if imgs:
        inp.width, inp.height, inp.encoding = int(imgs[0].width), int(imgs[0].height), imgs[0].encoding
        st = [stamp_ns(m) for m in imgs]
        inp.fps = (len(st) - 1) / ((st[-1] - st[0]) * 1e-9) if len(st) > 1 and st[-1] > st[0] else 0.0
    inp.has_gt = bool(msgs[names.TOPIC_GT_JOINT_STATES])
    return inp


def segmenter_cpu_ms(video: Path, background: Path) -> float:
    """CPU ms per frame of the background-subtraction segmenter (default config, learned background)."""
    from gait_tracker.segmentation import Segmenter, read_video

    frames = read_video(video)
    seg = Segmenter()
    seg.learn_background(read_video(background))
    t0 = time.process_time()
    for f in frames:
        seg.step(f)
    return 1e3 * (time.process_time() - t0) / max(1, len(frames))


def prepare_inputs(plan: Plan, work: Path, data: Path, log: Log) -> tuple[dict[str, Input], dict[str, str]]:
    from gait_bringup.import_footage import import_footage
    from gait_sim.make_bag import BagSpec, write_bag

    inputs: dict[str, Input] = {}
    skipped: dict[str, str] = {}
    d = work / 'inputs'
    default = ROOT / 'bags' / 'default'
    if plan.base_frames:
        bag = d / 'bundled'
        derive_bag(default, bag, max_frames=plan.base_frames)
        src = f'`bags/default`, first {plan.base_frames} frames'
    else:
        bag, src = default, '`bags/default` as committed'
    inputs['bundled'] = describe_bag(Input('bundled', bag, 'bundled', src))
    base = inputs['bundled']
    longer = sorted(k for k in plan.lengths if k > 1)
    if longer:
        n_base = base.frames
        longest = d / f'walk_x{longer[-1]}'
        turns = write_walk_bag(longest, n_base * longer[-1])
        for k in longer:
            name = f'walk_x{k}'
            if k != longer[-1]:
                derive_bag(longest, d / name, max_frames=n_base * k)
            n_turns = sum(1 for f in turns if f < n_base * k)
            inputs[name] = describe_bag(Input(name, d / name, f'bundled walk x{k}',
                                              f'the bundled walker (same `BagSpec`, same first {n_base} frames) '
                                              f'walking on, back and forth across the view for {k}x the frames: '
                                              f'{n_turns} turn{"" if n_turns == 1 else "s"} on the spot at a double '
                                              'support (ground truth '
                                              'mirrored with it)', mediapipe=False, kind='length', factor=k))
    for w, h in plan.sizes:
        name = f'bundled_{w}x{h}'
        info = derive_bag(base.bag, d / name, size=(w, h))
        how = f'upscaled x{info["scale"]:g}'
        if any(info['pad']):
            how += f', padded by {info["pad"][0]} px left/right and {info["pad"][1]} px top/bottom (edge pixels)'
        inputs[name] = describe_bag(Input(name, d / name, f'bundled {w}x{h}', f'the bundled sequence {how}; '
                                          'camera_info and ground truth adjusted', kind='size'))
    log(f'bundled variants ready: {", ".join(inputs)}')
    casia = data / 'casia_b_090'
    video, bkgrd = casia / '001-nm-01-090.avi', casia / '001-bkgrd-090.avi'
    if video.is_file() and bkgrd.is_file():
        import_footage(video, d / 'casia', background=bkgrd, overwrite=True)
        inp = describe_bag(Input('casia', d / 'casia', 'CASIA-B 001 nm-01',
                                 '`001-nm-01-090.avi`, masks by the segmenter with the background learned '
                                 'from `001-bkgrd-090.avi` (`import_footage --background`)'))
        inp.segmenter_cpu_ms = segmenter_cpu_ms(video, bkgrd)
        lab = ROOT / 'docs' / 'labels' / 'casia_001-nm-01-090.txt'
        inp.labels = lab if lab.is_file() else None
        inputs['casia'] = inp
    else:
        skipped['casia'] = f'{video} or {bkgrd} not found (real data is read from --data, never copied)'
    davis = data / 'davis_lucia'
    if (davis / 'JPEGImages').is_dir() and (davis / 'Annotations').is_dir():
        import_footage(davis / 'JPEGImages', d / 'davis', masks=davis / 'Annotations', overwrite=True)
        inp = describe_bag(Input('davis', d / 'davis', 'DAVIS lucia',
                                 '`JPEGImages/`, the hand-annotated `Annotations/` as masks, 25 fps '
                                 '(`import_footage --masks`)'))
        lab = ROOT / 'docs' / 'labels' / 'davis_lucia.txt'
        inp.labels = lab if lab.is_file() else None
        inputs['davis'] = inp
    else:
        skipped['davis'] = f'{davis}/JPEGImages or Annotations not found'
    for name, why in skipped.items():
        log(f'{name}: skipped: {why}')
    write_bag(d / 'live720', BagSpec(width=720, height=480, fps=30.0, n_frames=plan.live_frames, encoding='rgb8'),
              overwrite=True)
    inputs['live720'] = describe_bag(Input('live720', d / 'live720', 'rendered 720x480 rgb8',
                                           f'`make_bag` walker, {plan.live_frames} frames at 30 fps, rgb8',
                                           mediapipe=plan.live_offline, kind='live'))
    return inputs, skipped


# ------------------------------------------------------------------------------------------------------
# Offline runs (one fresh process each)
# ------------------------------------------------------------------------------------------------------
def _vm_hwm_mb() -> float:
    """Peak resident set of this process image (MiB).

    ``VmHWM`` from /proc, not ``ru_maxrss``: on Linux the latter survives fork + exec, so a child would
    report its parent's peak.
    """
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _worker(spec_path: str) -> int:
    """``--worker SPEC``: one ``process_bag`` run, its measurements written to ``spec['result']``."""
    spec = json.loads(Path(spec_path).read_text())
    from gait_bringup.pipeline import load_params
    from gait_bringup.process import process_bag

    params = load_params()
    for node, kv in spec.get('params', {}).items():
        params.setdefault(node, {}).update(kv)
    rss0 = _vm_hwm_mb()
    c0 = time.process_time()
    summary, report = process_bag(spec['in'], spec['out'], params=params, overwrite=True)
    cpu = time.process_time() - c0
    t = summary.stage_cpu_s
    if t is None:
        msg = 'process_bag returned a summary without per-stage CPU times'
        raise RuntimeError(msg)
    res = {'frames_in': summary.frames_in, 'joint_states': summary.joint_states, 'key_frames': summary.key_frames,
           'footprints': summary.footprints, 'statuses': summary.statuses, 'outcomes': summary.outcomes,
           'mean_rqi': summary.rqi_sum / summary.rqi_n if summary.rqi_n else None,
           'cadence': summary.cadence if math.isfinite(summary.cadence) else None, 'wall_s': summary.wall_s,
           'stage_cpu_s': {'tracker': t.tracker, 'keyframes': t.keyframes, 'fitter': t.fitter},
           'cpu_total_s': cpu, 'rss_before_mb': rss0,
           'peak_rss_mb': _vm_hwm_mb(),
           'read_report': report.summary(), 'truncated': report.truncated,
           'fitter_renders': list(summary.fitter_renders) if summary.fitter_renders is not None else None}
    Path(spec['result']).write_text(json.dumps(res))
    return 0


def run_offline(work: Path, name: str, inp: Input, mode: str, log: Log) -> dict:
    runs = work / 'runs'
    runs.mkdir(parents=True, exist_ok=True)
    result = runs / f'{name}.json'
    spec = {'in': str(inp.bag), 'out': str(runs / f'{name}.out'), 'result': str(result),
            'params': {'gait_fitter': {'mode': mode}}}
    spec_path = runs / f'{name}.spec.json'
    spec_path.write_text(json.dumps(spec))
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, '-m', 'gait_eval.bench', '--worker', str(spec_path)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        log(f'offline {name}: FAILED (exit {proc.returncode}): {proc.stderr.strip()[-800:]}')
        return {'name': name, 'input': inp.name, 'mode': mode, 'error': proc.stderr.strip()[-800:]}
    res = json.loads(result.read_text())
    res.update(name=name, input=inp.name, mode=mode, out=spec['out'], process_wall_s=time.monotonic() - t0)
    n = max(1, res['frames_in'])
    res['fps'] = res['frames_in'] / res['wall_s'] if res['wall_s'] > 0 else None
    res['ms_per_frame'] = {k: 1e3 * v / n for k, v in res['stage_cpu_s'].items()}
    res['ms_per_frame']['other'] = 1e3 * (res['cpu_total_s'] - sum(res['stage_cpu_s'].values())) / n
    res['cpu_ms_per_frame'] = 1e3 * res['cpu_total_s'] / n
    log(f'offline {name}: {res["frames_in"]} frames, {res["fps"]:.2f} fps, '
        f'{res["cpu_ms_per_frame"]:.1f} CPU ms/frame (fitter {res["ms_per_frame"]["fitter"]:.1f}), '
        f'peak {res["peak_rss_mb"]:.0f} MiB')
    return res


# ------------------------------------------------------------------------------------------------------
# Evaluation helpers
# ------------------------------------------------------------------------------------------------------
def rmse_deg(est: np.ndarray, gt: np.ndarray, *, swap: np.ndarray | list | None = None,
             segments: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
    """Per-column RMSE (deg) of angle arrays (rad), with the better left/right assignment.

    ``swap`` is the column permutation that exchanges left and right. The assignment is chosen once per
    segment (``segments``: one id per row; default: one segment, a global assignment). Returns
    (rmse, swapped in the first segment).
    """
    ok = np.all(np.isfinite(est), axis=1) & np.all(np.isfinite(gt), axis=1)
    if not ok.any():
        return np.full(est.shape[1], np.nan), False
    e, g = est[ok], gt[ok]
    seg = np.zeros(len(e), int) if segments is None else np.asarray(segments)[ok]
    sq = np.zeros(e.shape[1])
    first_swapped = None
    for sid in dict.fromkeys(seg.tolist()):
        sel = seg == sid
        d1 = np.sum((e[sel] - g[sel]) ** 2, axis=0)
        d2 = np.sum((e[sel][:, swap] - g[sel]) ** 2, axis=0) if swap is not None else d1
        use2 = swap is not None and d2.sum() < d1.sum()
        sq += d2 if use2 else d1
        if first_swapped is None:
            first_swapped = use2
    return np.degrees(np.sqrt(sq / len(e))), bool(first_swapped)


def direction_segments(yaws: ArrayLike) -> np.ndarray:
    """Segment ids of a ground-truth walk: a new segment at every change of heading (a turn)."""
    y = np.asarray(yaws, float)
    turn = np.r_[False, np.abs(np.diff(np.cos(y))) > 1.0]
    return np.cumsum(turn)


def match_events(found, truth, *, tol: int = KEY_FRAME_TOL, lo: int | None = None, hi: int | None = None) -> dict:
    """One-to-one nearest matching of detected to true frame indices within ``tol``.

    Detections outside ``[lo - tol, hi + tol]`` (the labelled range) are not scored.
    """
    truth = sorted(int(t) for t in truth if (lo is None or t >= lo) and (hi is None or t <= hi))
    found = sorted(int(f) for f in found if (lo is None or f >= lo - tol) and (hi is None or f <= hi + tol))
    pairs = sorted((abs(f - t), f, t) for f in found for t in truth if abs(f - t) <= tol)
    used_f, used_t, errs = set(), set(), []
    for _d, f, t in pairs:
        if f in used_f or t in used_t:
            continue
        used_f.add(f)
        used_t.add(t)
        errs.append(f - t)
    return {'truth': truth, 'found': found, 'hits': len(errs), 'recall': len(errs) / len(truth) if truth else None,
            'precision': len(errs) / len(found) if found else None,
            'mean_abs_err': float(np.mean(np.abs(errs))) if errs else None,
            'mean_err': float(np.mean(errs)) if errs else None}


def read_labels(path: Path) -> tuple[list[int], tuple[int, int] | None]:
    """Frame indices of a docs/labels file and its "fully inside" range (from the header), if stated."""
    frames, rng = [], None
    for line in path.read_text().splitlines():
        s = line.strip()
        if s.startswith('#'):
            m = re.search(r'fully inside.*?frames\s+(\d+)\s*\.\.\s*(\d+)', s)
            if m:
                rng = (int(m.group(1)), int(m.group(2)))
            continue
        m = re.match(r'(\d+)', s)
        if m:
            frames.append(int(m.group(1)))
    return frames, rng


def mp_series(seq: dict) -> dict:
    """Sagittal angles (rad) and ankle separation (px) per frame from MediaPipe's 2D landmarks.

    Thigh (hip -> knee) and shank (knee -> ankle) angles from the image's downward vertical, positive
    toward the walking direction; knee flexion = thigh - shank. The walking direction is the side the
    face points to (nose relative to the ears' midpoint), over the whole sequence.
    """
    lms = seq['landmarks']
    n = len(lms)
    facing = [lm[MP['nose']][0] - 0.5 * (lm[MP['l_ear']][0] + lm[MP['r_ear']][0]) for lm in lms if lm]
    direction = 1.0 if (np.median(facing) if facing else 1.0) >= 0 else -1.0
    series = {k: np.full(n, np.nan) for k in ('l_p_hip', 'r_p_hip', 'l_knee', 'r_knee', 'ankle_sep')}
    for i, lm in enumerate(lms):
        if not lm:
            continue
        P = {k: np.array(lm[j][:2]) for k, j in MP.items()}
        for side in ('l', 'r'):
            th, sh = P[f'{side}_knee'] - P[f'{side}_hip'], P[f'{side}_ankle'] - P[f'{side}_knee']
            a_th = math.atan2(direction * th[0], th[1])
            a_sh = math.atan2(direction * sh[0], sh[1])
            series[f'{side}_p_hip'][i] = a_th
            series[f'{side}_knee'][i] = a_th - a_sh
        series['ankle_sep'][i] = abs(P['l_ankle'][0] - P['r_ankle'][0])
    return {**series, 'direction': direction}


def spread_key_frames(sep: np.ndarray, *, half_window: int = 3, prominence: float = 0.25) -> list[int]:
    """Double-support frames from a feet/ankle separation series: maxima of a +-``half_window`` window
    (all finite; the first of equal values) that rise above the lowest value within twice that window by
    at least ``prominence`` x (90th - 10th percentile) of the series.
    """
    x = np.asarray(sep, float)
    fin = x[np.isfinite(x)]
    if fin.size < 2 * half_window + 1:
        return []
    span = np.percentile(fin, 90) - np.percentile(fin, 10)
    out = []
    for i in range(half_window, len(x) - half_window):
        w = x[i - half_window:i + half_window + 1]
        if not np.all(np.isfinite(w)) or int(np.argmax(w)) != half_window:
            continue
        wide = x[max(0, i - 2 * half_window):i + 2 * half_window + 1]
        if x[i] - np.nanmin(wide) >= prominence * span:
            out.append(i)
    return out


def pct(values, q) -> float | None:
    v = np.asarray(values, float)
    return float(np.percentile(v, q)) if v.size else None


# ------------------------------------------------------------------------------------------------------
# Analysis of one offline run's output bag
# ------------------------------------------------------------------------------------------------------
def analyse_run(run: dict, inp: Input, gt_cache: dict) -> dict:
    """Per-frame series and accuracy of an offline run (reads its output bag)."""
    out = read_topics(run['out'], [names.TOPIC_STATUS, names.TOPIC_JOINT_STATES, names.TOPIC_KEY_FRAMES,
                                   names.TOPIC_TRACKS, names.TOPIC_CYCLE])
    st = out[names.TOPIC_STATUS]
    a: dict[str, Any] = {'frames': [int(s.frame_index) for s in st],
                         'rqi': [float(s.rqi) if s.outcome == 0 else None for s in st],
                         'phase': [float(s.phase) if s.outcome == 0 else None for s in st],
                         'timing': [s.timing for s in st],
                         'stamp_to_index': {stamp_ns(s): int(s.frame_index) for s in st}}
    a['key_frames'] = [int(k.frame_index) for k in out[names.TOPIC_KEY_FRAMES]]
    a['key_frame_lags'] = [int(k.confirmed_frame_index) - int(k.frame_index) for k in out[names.TOPIC_KEY_FRAMES]]
    cyc = out[names.TOPIC_CYCLE]
    a['lag_frames'] = int(cyc[-1].lag_frames) if cyc else 0
    tr = out[names.TOPIC_TRACKS]
    a['trajectory'] = [(int(t.frame_index), float(t.trajectory_y)) for t in tr if t.has_trajectory]
    poses = {}
    for js in out[names.TOPIC_JOINT_STATES]:
        idx = a['stamp_to_index'].get(stamp_ns(js))
        if idx is not None:
            poses[idx] = np.asarray(js.position, float)
    a['poses'] = poses
    if inp.has_gt:
        gt = gt_cache.get(inp.name)
        if gt is None:
            msgs = read_topics(inp.bag, [names.TOPIC_IMAGE, names.TOPIC_GT_JOINT_STATES, names.TOPIC_GT_KEY_FRAMES])
            index = {stamp_ns(m): i for i, m in enumerate(msgs[names.TOPIC_IMAGE])}
            gpose = {index[stamp_ns(j)]: np.asarray(j.position, float) for j in msgs[names.TOPIC_GT_JOINT_STATES]
                     if stamp_ns(j) in index}
            gt = {'poses': gpose, 'key_frames': [int(k.frame_index) for k in msgs[names.TOPIC_GT_KEY_FRAMES]],
                  'n': len(index)}
            gt_cache[inp.name] = gt
        common = sorted(set(poses) & set(gt['poses']))
        if common:
            est = np.array([poses[i][4:] for i in common])
            ref = np.array([gt['poses'][i][4:] for i in common])
            segs = direction_segments([gt['poses'][i][3] for i in common])
            r, swapped = rmse_deg(est, ref, swap=SWAP8, segments=segs)
            a['turns'] = int(segs[-1])
            a['rmse_deg'] = dict(zip(names.JOINT_NAMES[4:], [float(x) for x in r], strict=True))
            a['rmse_swapped'] = swapped
            a['rmse_frames'] = len(common)
        # Mean RQI per pass (a pass = frames between turns of the ground-truth walker).
        idx_all = sorted(gt['poses'])
        segs_all = direction_segments([gt['poses'][i][3] for i in idx_all])
        rq = dict(zip(a['frames'], a['rqi'], strict=True))
        a['pass_rqi'] = []
        for sid in dict.fromkeys(segs_all.tolist()):
            vals = [rq[i] for i, g in zip(idx_all, segs_all, strict=True) if g == sid and rq.get(i) is not None]
            a['pass_rqi'].append(float(np.mean(vals)) if vals else None)
        n = gt['n']
        a['kf_eval'] = match_events(a['key_frames'], gt['key_frames'], lo=3, hi=n - 1 - a['lag_frames'])
        a['kf_truth_kind'] = 'ground truth'
    elif inp.labels is not None:
        frames, rng = read_labels(inp.labels)
        lo, hi = rng if rng else (None, None)
        a['kf_eval'] = match_events(a['key_frames'], frames, lo=lo, hi=hi)
        a['kf_truth_kind'] = f'labels ({inp.labels.name})'
    return a


def hip_knee_mean(rmse: dict | None) -> float | None:
    if not rmse:
        return None
    v = [rmse[k] for k in HIP_KNEE if rmse.get(k) is not None and math.isfinite(rmse[k])]
    return float(np.mean(v)) if v else None


# ------------------------------------------------------------------------------------------------------
# MediaPipe
# ------------------------------------------------------------------------------------------------------
def bench_python() -> Path:
    return ROOT / '.bench-venv' / 'bin' / 'python'


def run_mediapipe(work: Path, inputs: dict[str, Input], log: Log, *, tag: str = '',
                  export: bool = True) -> tuple[dict | None, str]:
    py = bench_python()
    if not py.exists():
        return None, f'{py} not found: `make bench` creates it (src/gait_eval/bench.mk); MediaPipe skipped'
    args = []
    for inp in inputs.values():
        if inp.mediapipe:
            d = work / 'frames' / inp.name
            if export or not d.is_dir():
                export_frames(inp.bag, d)
            args.append(f'{inp.name}={d}')
    if export:
        log(f'frames exported for MediaPipe: {", ".join(a.split("=")[0] for a in args)}')
    out = work / f'mediapipe{tag}.json'
    env = {k: v for k, v in os.environ.items() if not k.startswith(('PYTHON', 'LD_LIBRARY', 'AMENT', 'VIRTUAL_ENV'))}
    env['GLOG_minloglevel'] = '2'
    env['TF_CPP_MIN_LOG_LEVEL'] = '2'
    proc = subprocess.run([str(py), str(Path(__file__).with_name('bench_mediapipe.py')), '--out', str(out), *args],
                          capture_output=True, text=True, env=env)
    (work / f'mediapipe{tag}.log').write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        return None, f'bench_mediapipe.py failed (exit {proc.returncode}): {proc.stderr.strip()[-600:]}'
    data = json.loads(out.read_text())
    for s in data['sequences']:
        log(f'mediapipe {s["name"]}: {f1(s.get("fps"))} fps, person in {s.get("detected", 0)}/{s["n_frames"]} frames')
    return data, ''


def best_round(runs: list[dict]) -> dict:
    """The least-disturbed of the rounds of one offline run (lowest total CPU), with every round's CPU ms/frame
    and fps in ``rounds_cpu_ms`` / ``rounds_fps`` (the outputs are the same: the pipeline is deterministic)."""
    ok = [r for r in runs if _ok(r)]
    if not ok:
        return runs[0]
    best = dict(min(ok, key=lambda r: r['cpu_total_s']))
    best['rounds_cpu_ms'] = [r['cpu_ms_per_frame'] for r in ok]
    best['rounds_fps'] = [r['fps'] for r in ok]
    return best


def merge_mediapipe(passes: list[dict]) -> dict | None:
    """Per sequence, the MediaPipe pass with the highest fps (``fps_rounds``: every pass's fps)."""
    if not passes:
        return None
    out = dict(passes[0])
    seqs = []
    for i, seq in enumerate(passes[0]['sequences']):
        same = [p['sequences'][i] for p in passes if i < len(p['sequences'])
                and p['sequences'][i]['name'] == seq['name'] and p['sequences'][i].get('fps')]
        best = dict(max(same, key=lambda q: q['fps'])) if same else dict(seq)
        best['fps_rounds'] = [q['fps'] for q in same]
        seqs.append(best)
    out['sequences'] = seqs
    return out


def analyse_mediapipe(mp: dict, inputs: dict[str, Input], analyses: dict[str, dict], gt_cache: dict) -> dict:
    out = {}
    for seq in mp['sequences']:
        name = seq['name']
        inp = inputs[name]
        if seq.get('error') or not seq.get('n_frames'):
            continue
        ser = mp_series(seq)
        n = seq['n_frames']
        r = {'fps': seq['fps'], 'cpu_ms_per_frame': seq['cpu_ms_per_frame'], 'init_s': seq['init_s'],
             'detected': seq['detected'], 'n_frames': n, 'direction': ser['direction'],
             'frame_ms_p50': p50 * 1e3 if (p50 := pct(seq['frame_s'], 50)) is not None else None,
             'series': {k: ser[k].tolist() for k in ('l_p_hip', 'r_p_hip', 'l_knee', 'r_knee', 'ankle_sep')}}
        mp4 = np.stack([ser[k] for k in HIP_KNEE], axis=1)
        swap4 = [1, 0, 3, 2]
        gt = gt_cache.get(name)
        if gt is not None:
            idx = [i for i in range(n) if i in gt['poses']]
            ref = np.array([[gt['poses'][i][j] for j in HIP_KNEE.values()] for i in idx])
            segs = direction_segments([gt['poses'][i][3] for i in idx])
            rm, _ = rmse_deg(mp4[idx], ref, swap=swap4, segments=segs)
            r['rmse_vs_gt'] = dict(zip(HIP_KNEE, [float(x) for x in rm], strict=True))
            rm, _ = rmse_deg(mp4[idx], ref, swap=swap4, segments=np.arange(len(idx)))
            r['rmse_vs_gt_per_frame_lr'] = dict(zip(HIP_KNEE, [float(x) for x in rm], strict=True))
        for mode in ('keyframe', 'per_frame'):
            a = analyses.get(f'{name}:{mode}')
            if a is None:
                continue
            idx = [i for i in range(n) if i in a['poses']]
            if not idx:
                continue
            ours = np.array([[a['poses'][i][j] for j in HIP_KNEE.values()] for i in idx])
            rm, _ = rmse_deg(mp4[idx], ours, swap=swap4)
            r[f'rmse_vs_{mode}'] = dict(zip(HIP_KNEE, [float(x) for x in rm], strict=True))
        kfs = spread_key_frames(ser['ankle_sep'])
        r['key_frames'] = kfs
        if gt is not None:
            a = analyses.get(f'{name}:keyframe')
            lag = a['lag_frames'] if a else 0
            r['kf_eval'] = match_events(kfs, gt['key_frames'], lo=3, hi=gt['n'] - 1 - lag)
        elif inp.labels is not None:
            frames, rng = read_labels(inp.labels)
            lo, hi = rng if rng else (None, None)
            r['kf_eval'] = match_events(kfs, frames, lo=lo, hi=hi)
        out[name] = r
    return out


# ------------------------------------------------------------------------------------------------------
# Live
# ------------------------------------------------------------------------------------------------------
def run_live_suite(work: Path, inp: Input, log: Log, plan: Plan) -> list[dict]:
    """The chain at the bag's rate and unpaced (full mode: also at half its unpaced rate, "light load", and a
    longer walk of ``plan.sustained_frames`` offered at ``SUSTAINED_RATE`` times its rate, "sustained"), then the
    relays the same way (quick mode: ``relay:chain`` only).
    """
    from gait_eval import bench_live

    runs: list[dict] = []

    def one(kind: str, rate: float, role: str, bag: Path | None = None, rep: int = 0, max_ahead: int = 0) -> dict:
        label = f'{kind} @ ' + (f'{rate * inp.fps:.3g} fps' if rate else 'unpaced')
        if max_ahead:
            label += f' (at most {max_ahead} ahead)'
        elif not rate and kind.startswith('chain'):
            label += ' (open loop)'
        if role == 'light':
            label += ' (light load)'
        if role == 'sustained':
            label += f' ({plan.sustained_frames} frames, sustained, run {rep + 1})'
        r = bench_live.run(bag or inp.bag, kind=kind, rate=rate, bag_fps=inp.fps, name=label, max_ahead=max_ahead,
                           log_dir=work / 'live' / f'{kind.replace(":", "_")}_{role}{rep or ""}')
        d = r.as_dict()
        d['role'] = role
        lat = [x[1] * 1e3 for x in r.latencies]
        once = [x[1] * 1e3 for x in r.latencies if not x[2]]
        held = [x[1] * 1e3 for x in r.latencies if x[2]]
        # Steady state: images sent after the first JointState came back (the chain is warm and has a cycle).
        steady = [x[1] * 1e3 for x in r.latencies if r.first_js_s is not None and x[3] > r.first_js_s]
        d['lat_ms'] = {'all': _lat_stats(lat), 'at_once': _lat_stats(once), 'held': _lat_stats(held),
                       'steady': _lat_stats(steady)}
        d['lat_series'] = [[x[0], round(x[1] * 1e3, 2)] for x in r.latencies]
        d['lat_all_ms'] = lat
        d['lat_once_ms'] = once
        d['window'] = _answer_window(r)
        n = max(1, r.frames)
        d['cpu_ms_per_frame'] = {k: 1e3 * v / n for k, v in r.cpu_s.items()}
        d['cpu_pct'] = {k: 100 * v / r.wall_s for k, v in r.cpu_s.items()} if r.wall_s > 0 else {}
        runs.append(d)
        p95 = d['lat_ms']['at_once']['p95']
        log(f'live {label}: {r.statuses}/{r.frames} answered, {r.joint_states} JointStates ({r.shed} shed), '
            f'{r.sustained_fps:.1f} fps sustained, p95 at once '
            f'{"n/a" if p95 is None else f"{p95:.1f} ms"}{"; " + r.error if r.error else ""}')
        return d

    one('chain', 1.0, 'paced')
    one('chain:refined', 1.0, 'refined')
    top = one('chain', 0.0, 'max', max_ahead=MAX_AHEAD)
    one('chain', 0.0, 'burst')
    if not plan.quick and top['sustained_fps'] and math.isfinite(top['sustained_fps']):
        one('chain', min(1.0, 0.5 * top['sustained_fps'] / inp.fps), 'light')
    if plan.sustained_frames:
        from gait_sim.make_bag import BagSpec

        long_bag = work / 'live720_long'  # the same walker walking back and forth across the view
        write_walk_bag(long_bag, plan.sustained_frames,
                       spec=BagSpec(width=720, height=480, fps=inp.fps, encoding='rgb8'))
        for rep in range(SUSTAINED_RUNS):  # its rate varies from run to run: each is reported
            one('chain', SUSTAINED_RATE, 'sustained', long_bag, rep)
    for kind in ('relay:chain',) + (() if plan.quick else ('relay:image',)):
        one(kind, 1.0, 'paced')
        one(kind, 0.0, 'max')
    return runs


def _answer_window(r) -> dict:
    """JointStates a second while images were still being offered, from 1 s after the first JointState (the hold
    for the first key frame and its burst excluded) to the last image sent; ``None`` figures for a window under a
    second."""
    t0 = (r.first_js_s or 0.0) + 1.0
    t1 = r.play_s
    got = sum(1 for _, lat, _, sent in r.latencies if t0 <= sent + lat <= t1)
    ok = r.first_js_s is not None and t1 - t0 >= 1.0
    return {'from_s': t0, 'to_s': t1, 'joint_states': got if ok else None,
            'rate': got / (t1 - t0) if ok else None}


def _lat_stats(ms: list[float]) -> dict:
    if not ms:
        return {'n': 0, 'p50': None, 'p95': None, 'max': None, 'mean': None}
    return {'n': len(ms), 'p50': pct(ms, 50), 'p95': pct(ms, 95), 'max': float(np.max(ms)), 'mean': float(np.mean(ms))}


# ------------------------------------------------------------------------------------------------------
# Plots
# ------------------------------------------------------------------------------------------------------
def _clean(v):
    """JSON-safe: NaN/inf -> None, numpy -> Python."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def plot_data(inputs, offline, analyses, mpa, live, plan) -> dict:
    from gait_fitter.motion import MotionModel

    prior = MotionModel.default()
    seqs = [n for n in ('bundled', 'casia', 'davis') if n in inputs and f'{n}:keyframe' in analyses]
    data: dict = {'trajectories': [], 'joints': [], 'rqi': [], 'latency': [], 'scaling': {}}
    for n in seqs:
        a = analyses[f'{n}:keyframe']
        inp = inputs[n]
        t = {'name': inputs[n].title, 'frames': [f for f, _ in a['trajectory']], 'y': [y for _, y in a['trajectory']],
             'ours': a['key_frames'], 'truth': [], 'truth_label': ''}
        if inp.has_gt:
            t['truth'], t['truth_label'] = analyses.get('_gt_kf', {}).get(n, []), 'ground truth'
        elif inp.labels is not None:
            t['truth'], t['truth_label'] = read_labels(inp.labels)[0], 'labels'
        if n in mpa:
            t['mediapipe'] = mpa[n]['key_frames']
            t['ankle_sep'] = mpa[n]['series']['ankle_sep']
        data['trajectories'].append(t)
        # Joint curves: ours, per-frame, MediaPipe, ground truth, and the normative prior at our phase.
        frames = sorted(a['poses'])
        series = {}
        ref_name = None

        def curves(poses: dict, idx: list[int]) -> dict:
            return {k: [float(np.degrees(poses[i][j])) if i in poses else None for i in idx] for k, j in HIP_KNEE.items()}

        gt = None
        if inp.has_gt and 'rmse_deg' in a:
            from_gt = analyses.get('_gt', {}).get(n)
            gt = from_gt
        if gt is not None:
            series['ground truth'] = curves(gt, frames)
            ref_name = 'ground truth'
        ours = {i: p.copy() for i, p in a['poses'].items()}
        if a.get('rmse_swapped'):
            for p in ours.values():
                p[4:] = p[4:][SWAP8]
        series['ours (key-frame)'] = curves(ours, frames)
        if ref_name is None:
            ref_name = 'ours (key-frame)'
        pf = analyses.get(f'{n}:per_frame')
        if pf is not None:
            pposes = {i: p.copy() for i, p in pf['poses'].items()}
            if pf.get('rmse_swapped'):
                for p in pposes.values():
                    p[4:] = p[4:][SWAP8]
            series['per-frame fit'] = curves(pposes, frames)
        if n in mpa:
            ms = mpa[n]['series']
            mp_arr = {i: np.r_[np.zeros(4), [ms[k][i] if i < len(ms[k]) else np.nan for k in HIP_KNEE], np.zeros(4)]
                      for i in frames}
            # the better global left/right assignment against the reference curves
            ref = series[ref_name]
            e1 = e2 = 0.0
            for k, ks in (('l_p_hip', 'r_p_hip'), ('r_p_hip', 'l_p_hip'), ('l_knee', 'r_knee'), ('r_knee', 'l_knee')):
                for i, f in enumerate(frames):
                    v, r1 = mp_arr[f][HIP_KNEE[k]], ref[k][i]
                    v2 = mp_arr[f][HIP_KNEE[ks]]
                    if r1 is not None and np.isfinite(v) and np.isfinite(v2):
                        e1 += (np.degrees(v) - r1) ** 2
                        e2 += (np.degrees(v2) - r1) ** 2
            if e2 < e1:
                for p in mp_arr.values():
                    p[4:8] = p[4:8][[1, 0, 3, 2]]
            series['MediaPipe'] = curves(mp_arr, frames)
        phases = [a['phase'][a['frames'].index(i)] if i in a['frames'] else None for i in frames]
        pri = {}
        for i, ph in zip(frames, phases, strict=True):
            if ph is not None and math.isfinite(ph):
                pri[i] = np.r_[np.zeros(4), prior.angles(np.array([ph]))[0]]
        series['normative prior (our phase)'] = curves(pri, frames)
        data['joints'].append({'name': inp.title, 'key': n, 'frames': frames, 'series': series,
                               'key_frames': a['key_frames']})
        rq = {'key-frame': [[f, r] for f, r in zip(a['frames'], a['rqi'], strict=True) if r is not None]}
        if pf is not None:
            rq['per-frame'] = [[f, r] for f, r in zip(pf['frames'], pf['rqi'], strict=True) if r is not None]
        data['rqi'].append({'name': inp.title, 'series': rq, 'key_frames': a['key_frames']})
    for r in live:
        if r['role'] == 'sustained':  # a longer walk: its own row in the live table, not in the plots
            continue
        data['latency'].append({'name': r['name'], 'kind': r['kind'], 'paced': r['rate'] > 0, 'role': r['role'],
                                'all': r['lat_all_ms'], 'at_once': r['lat_once_ms'], 'series': r['lat_series']})
    length = []
    for k in plan.lengths:
        name = 'bundled' if k == 1 else f'walk_x{k}'
        o = offline.get(f'{name}:keyframe')
        if o and 'error' not in o:
            length.append({'label': f'{k}x ({o["frames_in"]} frames)', 'frames': o['frames_in'], 'ms': o['ms_per_frame'],
                           'cpu_s': o['cpu_total_s']})
    res = []
    for name in ['bundled'] + [f'bundled_{w}x{h}' for w, h in plan.sizes] + ['casia', 'davis']:
        o = offline.get(f'{name}:keyframe')
        if o and 'error' not in o:
            inp = inputs[name]
            res.append({'label': f'{inp.title} {inp.width}x{inp.height}' if name in ('casia', 'davis') else
                        f'{inp.width}x{inp.height}', 'mpx': inp.width * inp.height / 1e6, 'ms': o['ms_per_frame']})
    data['scaling'] = {'length': length, 'resolution': res}
    return _clean(data)


#: Overlay rows written under docs/ (the project's own renders) and only under the work folder (frames of the
#: licensed datasets, CASIA-B: research use; DAVIS: CC BY-NC, which must not be committed).
OVERLAY_OWN, OVERLAY_DATA = ('bundled',), ('casia', 'davis')


def overlay_strip(inputs, offline, analyses, path: Path, n_tiles: int = 6, seqs=OVERLAY_OWN) -> bool:
    """Rows of frames (one row per sequence in ``seqs``) with the fitted model's silhouette over them."""
    import cv2
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class
    from gait_common.msgconv import image_msg_to_array, mask_msg_to_bool

    rows = []
    for n in seqs:
        a = analyses.get(f'{n}:keyframe')
        if a is None or not a['poses']:
            continue
        fitted = sorted(a['poses'])
        picks = [fitted[round(i)] for i in np.linspace(0, len(fitted) - 1, n_tiles)]
        stamp_of = {i: s for s, i in a['stamp_to_index'].items()}
        want = {stamp_of[i]: i for i in picks}
        rqi = dict(zip(a['frames'], a['rqi'], strict=True))
        model, img, sil = {}, {}, {}
        for _topic, mt, _t, raw in read_raw(offline[f'{n}:keyframe']['out'], topics=[names.TOPIC_MODEL_MASK]):
            m = deserialize_message(raw, ros_message_class(mt))
            if stamp_ns(m) in want:
                model[want[stamp_ns(m)]] = mask_msg_to_bool(m)
        for topic, mt, _t, raw in read_raw(inputs[n].bag, topics=[names.TOPIC_IMAGE, names.TOPIC_MASK]):
            m = deserialize_message(raw, ros_message_class(mt))
            i = want.get(stamp_ns(m))
            if i is None:
                continue
            if topic.lstrip('/') == names.TOPIC_IMAGE:
                img[i] = image_msg_to_array(m)
            else:
                sil[i] = mask_msg_to_bool(m)
        tiles = []
        for i in picks:
            if i not in img or i not in model:
                continue
            im = img[i].copy()
            if im.ndim == 2:
                im = cv2.cvtColor(im, cv2.COLOR_GRAY2BGR)
            mm = model[i]
            green = im.copy()
            green[mm] = (0.45 * green[mm] + 0.55 * np.array([60, 220, 60])).astype(np.uint8)
            im = green
            cs, _ = cv2.findContours(mm.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(im, cs, -1, (0, 160, 0), max(1, im.shape[1] // 400))
            if i in sil:
                cs, _ = cv2.findContours(sil[i].astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
                cv2.drawContours(im, cs, -1, (0, 0, 255), max(1, im.shape[1] // 400))
            union = mm | sil.get(i, mm)
            ys, xs = np.nonzero(union)
            if ys.size:
                h = ys.max() - ys.min()
                m_ = int(0.12 * h) + 4
                y0, y1 = max(0, ys.min() - m_), min(im.shape[0], ys.max() + m_)
                cx = (xs.min() + xs.max()) // 2
                half = max(int(0.35 * (y1 - y0)), (xs.max() - xs.min()) // 2 + m_)
                x0, x1 = max(0, cx - half), min(im.shape[1], cx + half)
                im = im[y0:y1, x0:x1]
            im = cv2.resize(im, (round(im.shape[1] * 220 / im.shape[0]), 220), interpolation=cv2.INTER_AREA)
            r = rqi.get(i)
            cv2.rectangle(im, (0, 0), (im.shape[1], 18), (255, 255, 255), -1)
            cv2.putText(im, f'#{i} RQI {r:.2f}' if r is not None else f'#{i}', (3, 13), cv2.FONT_HERSHEY_SIMPLEX,
                        0.42, (0, 0, 0), 1, cv2.LINE_AA)
            tiles.append(im)
        if not tiles:
            continue
        row = np.hstack([np.pad(t, ((0, 0), (0, 4), (0, 0)), constant_values=255) for t in tiles])
        bar = np.full((24, row.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, f'{inputs[n].title}: green = fitted model (key-frame mode), red = input silhouette',
                    (4, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        rows.append(np.vstack([bar, row]))
    if not rows:
        return False
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 6), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.vstack(rows))
    return True


def make_plots(work: Path, out_dir: Path, data: dict) -> tuple[list[str], str, str]:
    py = bench_python()
    if not py.exists():
        return [], '', f'{py} not found: plots other than the overlay strip skipped (`make bench` creates it)'
    data_path = work / 'plot_data.json'
    data_path.write_text(json.dumps(data))
    env = {k: v for k, v in os.environ.items() if not k.startswith(('PYTHON', 'LD_LIBRARY', 'AMENT', 'VIRTUAL_ENV'))}
    env['MPLBACKEND'] = 'Agg'
    proc = subprocess.run([str(py), str(Path(__file__).with_name('bench_plots.py')), str(data_path), str(out_dir)],
                          capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        return [], '', f'bench_plots.py failed (exit {proc.returncode}): {proc.stderr.strip()[-600:]}'
    lines = proc.stdout.split()
    version = lines[0].split('=', 1)[1] if lines and lines[0].startswith('matplotlib=') else ''
    return [x for x in lines if x.endswith('.png')], version, ''


# ------------------------------------------------------------------------------------------------------
# Report
# ------------------------------------------------------------------------------------------------------
def f1(v, nd: int = 1, unit: str = '') -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return 'n/a'
    return f'{v:.{nd}f}{unit}'


def ratio(a, b, nd: int = 2) -> str:
    if a is None or b is None or not b:
        return 'n/a'
    return f'{a / b:.{nd}f}x'


def table(head: list[str], rows: list[list]) -> list[str]:
    out = ['| ' + ' | '.join(head) + ' |', '|' + '|'.join('---' for _ in head) + '|']
    out += ['| ' + ' | '.join(str(c) for c in r) + ' |' for r in rows]
    return out + ['']


def verdict(ok: bool | None) -> str:
    return 'n/a' if ok is None else ('**met**' if ok else '**missed**')


def write_report(path: Path, *, plan, machine, log, inputs, skipped, offline, analyses, mp, mp_note, mpa,
                 live, plots, plot_note, mpl_version, overlay_ok) -> None:
    L: list[str] = []
    mode = 'quick (`--quick`: shorter inputs, fewer runs)' if plan.quick else 'full'
    L += ['# Benchmarks', '',
          f'Generated by `make bench` ({mode}) on {machine["date"]}; the whole run took '
          f'{log.elapsed / 60:.1f} min. Every figure below was measured in that one run on the machine '
          'described here; nothing is copied from elsewhere. Regenerate with `make bench`; do not edit by hand.', '']
    # -- machine
    L += ['## Machine and versions', '']
    mv = mp['versions'] if mp else {}
    L += table(['item', 'value'], [
        ['CPU', f'{machine["cpu"]}, {machine["cpu_count"]} logical CPUs'], ['memory', machine['memory']],
        ['OS', machine['platform']], ['Python', machine['python']],
        ['numpy / OpenCV (main venv)', f'{machine["numpy"]} / {machine["cv2"]}'],
        ['rclpy / RMW / Fast DDS', f'{machine["rclpy"]} / {machine["rmw"]} {machine["rmw_version"]} / {machine["fastdds"]}'],
        ['rosbags', machine['rosbags']],
        ['MediaPipe / numpy / OpenCV (`.bench-venv`)',
         f'{mv.get("mediapipe", "n/a")} / {mv.get("numpy", "n/a")} / {mv.get("cv2", "n/a")}'],
        ['matplotlib (`.bench-venv`)', mpl_version or 'n/a'],
        ['git commit', machine['git_commit']],
        ['load average (1, 5, 15 min) at start / end', f'{machine["loadavg_start"]} / {sysinfo.loadavg()}'],
    ])
    L += ['The load average shows whether other work shared the 2 cores during the run; wall-clock rates '
          'suffer from it first, CPU times much less.', '']
    # -- targets
    L += ['## Targets', '']
    L += target_rows(plan, inputs, offline, analyses, mpa, live)
    # -- inputs
    L += ['## Inputs', '']
    rows = []
    for inp in inputs.values():
        truth = 'joint angles, key frames' if inp.has_gt else (f'key-frame labels `{inp.labels.name}`' if inp.labels
                                                               else '-')
        rows.append([inp.title, f'{inp.width}x{inp.height} {inp.encoding}', inp.frames, f'{inp.fps:.0f}', truth,
                     inp.source])
    L += table(['input', 'size', 'frames', 'fps', 'ground truth', 'made from'], rows)
    for n, why in skipped.items():
        L += [f'- **{n} skipped**: {why}']
    if skipped:
        L += ['']
    # -- offline
    L += offline_section(plan, inputs, offline, analyses)
    L += baseline_section(inputs, offline, analyses, mp, mp_note, mpa)
    L += live_section(inputs, live)
    # -- plots
    L += ['## Plots', '']
    captions = {
        'trajectory_keyframes.png': 'Head/shoulder trajectory (stabilised image row, up = up) with the key frames '
                                    'found (ours, MediaPipe ankle separation) and the truth (ground truth or labels).',
        'joint_curves_bundled.png': 'Hip and knee angles on the bundled bag: ours, per-frame fitting, MediaPipe, '
                                    'ground truth and the normative prior at our phase (unscaled).',
        'joint_curves_casia.png': 'Hip and knee angles on CASIA-B 001 nm-01 (no joint ground truth): ours, '
                                  'per-frame fitting, MediaPipe and the normative prior at our phase.',
        'joint_curves_davis.png': 'Hip and knee angles on DAVIS lucia (no joint ground truth).',
        'rqi.png': 'RQI (model / silhouette overlap over union) per frame, key-frame vs per-frame fitting.',
        'latency_hist.png': 'Latency from image publication to JointState receipt, chain vs relays.',
        'latency_timeline.png': 'The same latencies against the frame index: where the backlog builds and drains.',
        'scaling.png': 'CPU per frame by stage against sequence length and against image size.',
        'overlay_strip.png': 'The fitted model (green) over the frames of the bundled bag, input silhouette outline '
                             'in red. The same strip on the CASIA-B and DAVIS frames is written to '
                             '`overlay_strip_data.png` in the work folder (`out/bench/` by default) only: their '
                             'licences do not allow committing their frames.',
    }
    shown = list(plots) + (['overlay_strip.png'] if overlay_ok else [])
    for p in shown:
        L += [f'![{p}](bench/{p})', '', captions.get(p, p), '']
    if plot_note:
        L += [f'- {plot_note}', '']
    # -- rounds
    if plan.rounds > 1:
        L += ['## Rounds', '',
              f'The offline runs and the MediaPipe pass ran {plan.rounds} times, interleaved (offline, MediaPipe, '
              'offline, MediaPipe). The tables above use each run\'s least-disturbed round: the lowest CPU for '
              '`process`, the highest fps for MediaPipe. This table shows how far the rounds differed on this '
              'shared machine.', '']
        rows = []
        for key, o in offline.items():
            if _ok(o) and o.get('rounds_cpu_ms'):
                rows.append([key, ' / '.join(f1(v) for v in o['rounds_cpu_ms']),
                             ' / '.join(f1(v, 2) for v in o['rounds_fps']),
                             f1(max(o['rounds_cpu_ms']) / min(o['rounds_cpu_ms']), 2) + 'x'])
        for seq in (mp or {}).get('sequences', []):
            fr = seq.get('fps_rounds') or []
            if fr:
                rows.append([f'MediaPipe {seq["name"]}', '-', ' / '.join(f1(v, 1) for v in fr),
                             f1(max(fr) / min(fr), 2) + 'x'])
        L += table(['run', 'CPU ms/frame per round', 'fps per round', 'spread (max/min)'], rows)
    # -- how
    L += ['## How it was measured', '',
          '- **Offline**: `gait_bringup.process.process_bag` in a fresh Python process per run '
          '(`python -m gait_eval.bench --worker`), so the peak RSS (`VmHWM` of `/proc/self/status`) is that '
          'run\'s; '
          '"before" is the RSS after the imports. CPU per stage is `RunSummary.stage_cpu_s` '
          '(`time.process_time` around each stage call); "other" is the rest of the process\'s CPU time '
          '(bag reading and decompression, message (de)serialisation, writing the output bag). fps = frames / '
          'wall time of `process_bag` (bag I/O included).',
          '- **Segmenter**: `gait_tracker.segmentation.Segmenter` (default configuration) timed on the CASIA '
          'video with the background learned from the empty-room video, as `import --background` runs it; it '
          'is not part of `process`, whose input bag already holds the masks.',
          '- **Accuracy**: RMSE against the ground truth of the synthetic bags over the fitted frames, with the '
          'better of the two global left/right assignments (a lateral silhouette cannot tell the legs apart). '
          'Key frames: one-to-one matching within '
          f'+-{KEY_FRAME_TOL} frames; recall = matched / true, precision = matched / found, scored inside the '
          'labelled range (the labels\' "fully inside" range; for ground truth, frames 3 .. n-1-lag, which can '
          'be confirmed).',
          '- **MediaPipe Pose**: `mediapipe.solutions.pose.Pose(model_complexity=1, static_image_mode=False)`, '
          'a fresh instance per sequence, on the PNG frames exported from the very bags `process` read; the '
          'frames are decoded into memory first, so its fps is the model alone (BGR->RGB + `process`); '
          'CPU time includes its worker threads. Sagittal angles from its 2D landmarks: thigh (hip->knee) and '
          'shank (knee->ankle) from the image vertical, signed toward the walking direction (the side the nose '
          'points to); knee = thigh - shank. Key frames: maxima of the horizontal ankle separation over +-3 '
          'frames, rising by >= 25 % of its 10-90 % range above the neighbouring minimum (the labels\' own rule '
          'with a noise guard).',
          '- **Live**: `gait_eval.bench_live`: three processes on a private `ROS_DOMAIN_ID`, localhost '
          'discovery, started once "ready" (every subscription and link matched, then 1 s), the bag\'s image, '
          'mask and camera_info topics played from the bench process (`Player`). Latency = receipt of the '
          'JointState with stamp s minus publication of the image with stamp s, both on the bench process\'s '
          'monotonic clock. Dropped = images that got no FrameStatus ("lost") or were answered `skipped: shed` '
          '(dropped by the chain under overload). Sustained fps = JointStates / (last JointState - first image); '
          'answered fps = FrameStatuses / (last status - first image). Unpaced = as fast as the chain takes the '
          f'images: at most {MAX_AHEAD} published that the tracker has not answered on `gait/tracks` yet '
          '(`play --max-ahead`); "open loop" = every image at once, what the chain cannot take it sheds. '
          'Light load = paced at half the unpaced sustained rate. Steady state = the images sent after the first JointState came back. CPU per node = utime + stime from `/proc/PID/stat` between "ready" and the '
          'last answer; % = of one core over that span. "Held" frames are those the fitter keeps until the '
          'first key frame reaches it (index < the first KeyFrame\'s `confirmed_frame_index`); "at once" are '
          'the others.',
          '- **Relays** (`gait_eval.relay`): the same three-process topology, QoS and player, but each node '
          'takes the raw CDR bytes (no deserialisation) and publishes a pre-serialised message with the stamp '
          'patched in; `relay:chain` has the chain\'s message types, `relay:image` forwards the whole image at '
          'every hop.', '']
    L += ['Time per section of this run:', '']
    L += table(['section', 'wall time'], [[s, f'{t:.0f} s'] for s, t in log.sections])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(L).rstrip() + '\n')


def _ok(o) -> bool:
    return bool(o) and 'error' not in o


def target_rows(plan, inputs, offline, analyses, mpa, live) -> list[str]:
    rows = []
    # 1. process >= 10x MediaPipe on the same frames
    ratios = []
    for n, m in mpa.items():
        o = offline.get(f'{n}:keyframe')
        if _ok(o) and m.get('fps'):
            ratios.append((inputs[n].title, o['fps'], m['fps'], o['fps'] / m['fps']))
    if ratios:
        worst = min(ratios, key=lambda r: r[3])
        detail = '; '.join(f'{t}: {a:.1f} vs {b:.1f} fps = {r:.2f}x' for t, a, b, r in ratios)
        rows.append(['`process` fps >= 10x MediaPipe Pose fps on the same frames', detail,
                     f'worst {worst[3]:.2f}x of 10x', verdict(worst[3] >= 10)])
        # the step toward it: >= 3x on CASIA-B at 320x240, >= 2x on the rendered 720x480 rgb8 walk
        for n, goal in (('casia', 3.0), ('live720', 2.0)):
            r = next((x for x in ratios if x[0] == inputs[n].title), None) if n in inputs else None
            if r is not None:
                rows.append([f'`process` fps >= {goal:g}x MediaPipe Pose fps ({r[0]})',
                             f'{r[1]:.1f} vs {r[2]:.1f} fps', f'{r[3]:.2f}x of {goal:g}x', verdict(r[3] >= goal)])
    else:
        rows.append(['`process` fps >= 10x MediaPipe Pose fps', 'MediaPipe not run', 'n/a', 'n/a'])
    # 2. key-frame tuning >= 5x less CPU/frame than per-frame at equal or better accuracy
    for n in ('bundled', 'casia', 'davis'):
        k, p = offline.get(f'{n}:keyframe'), offline.get(f'{n}:per_frame')
        if not (_ok(k) and _ok(p)):
            continue
        kf, pf = k['ms_per_frame']['fitter'], p['ms_per_frame']['fitter']
        ak, ap = analyses.get(f'{n}:keyframe', {}), analyses.get(f'{n}:per_frame', {})
        ek, ep = hip_knee_mean(ak.get('rmse_deg')), hip_knee_mean(ap.get('rmse_deg'))
        if ek is not None and ep is not None:
            acc = f'hip/knee RMSE {ek:.1f} vs {ep:.1f} deg'
            acc_ok = ek <= ep
        else:
            acc = f'no joint ground truth (RQI {f1(k["mean_rqi"], 3)} vs {f1(p["mean_rqi"], 3)})'
            acc_ok = None
        r = pf / kf if kf else None
        ok = None if r is None else (r >= 5 and (acc_ok is None or acc_ok))
        if acc_ok is None and ok:
            ok = None  # cannot be judged without accuracy
        rows.append([f'key-frame fitter CPU/frame >= 5x less than per-frame, equal or better accuracy '
                     f'({inputs[n].title})',
                     f'fitter {kf:.1f} vs {pf:.1f} ms/frame; {acc}', ratio(pf, kf) + ' less CPU',
                     verdict(ok) if acc_ok is not None else verdict(r >= 5 if r else None) + ' (CPU only)'])
    # fitter renders of a fitted frame (its placement and output mask; the key-frame searches apart)
    per_fit = []
    for n in inputs:
        o = offline.get(f'{n}:keyframe')
        fr = o.get('fitter_renders') if _ok(o) else None
        if fr and fr[2]:
            per_fit.append((inputs[n].title, fr[1] / fr[2], (fr[0] - fr[1]) / max(o['frames_in'], 1)))
    if per_fit:
        worst_fit = max(per_fit, key=lambda x: x[1])
        rows.append(['fitter renders of a fitted frame (between the key-frame searches) <= 3 on average',
                     '; '.join(f'{t}: {a:.2f} (searches {b:.1f} a frame)' for t, a, b in per_fit),
                     f'worst {worst_fit[1]:.2f}', verdict(worst_fit[1] <= 3)])
    # 3. live
    by = {(r['kind'], r['role']): r for r in live}
    c_max, c_pace, c_light = by.get(('chain', 'max')), by.get(('chain', 'paced')), by.get(('chain', 'light'))
    t_max, c_burst = by.get(('relay:chain', 'max')), by.get(('chain', 'burst'))
    if c_max:
        tr = f'; transport alone (relays, open loop) {t_max["sustained_fps"]:.0f} fps' if t_max else ''
        flow = (f'unpaced with at most {c_max["ahead"]["limit"]} images ahead of the tracker answers '
                f'(`play --max-ahead`; {c_max["ahead"]["timeouts"]} waits given up)' if c_max.get('ahead')
                else 'unpaced')
        burst = (f'; open loop (all {c_burst["frames"]} images sent in {c_burst["play_s"]:.2f} s): '
                 f'{c_burst["sustained_fps"]:.1f} JointStates/s, {c_burst["joint_states"]} JointStates, '
                 f'{c_burst["shed"]} shed, {c_burst["lost"]} lost' if c_burst else '')
        rows.append(['live chain sustains >= 100 fps (720x480 rgb8)',
                     f'{c_max["sustained_fps"]:.1f} JointStates/s {flow}; {c_max["dropped"]} of {c_max["frames"]} '
                     f'dropped ({c_max["shed"]} shed, {c_max["lost"]} lost){burst}{tr}',
                     f'{c_max["sustained_fps"] / 100:.2f}x of 100 fps', verdict(c_max['sustained_fps'] >= 100)])
        sus_runs = [r for r in live if r['kind'] == 'chain' and r['role'] == 'sustained'
                    and r['window']['rate'] is not None]
        sus = ''
        if sus_runs:
            c0 = sus_runs[0]
            sus = (f'; the longer walk offered at {SUSTAINED_RATE * c0["bag_fps"]:.0f} fps for {c0["frames"]} frames '
                   f'(open loop), JointStates a second from 1 s after the first one (the first key '
                   f'frame\'s hold and burst apart) to the last image sent, in {len(sus_runs)} runs: '
                   + ', '.join(f'{r["window"]["rate"]:.1f} ({r["shed"]} shed)' for r in sus_runs))
        rows.append(['live chain sustains >= 60 JointStates/s unpaced (720x480 rgb8)',
                     f'{c_max["sustained_fps"]:.1f} JointStates/s {flow} ({c_max["frames"]} frames){burst}{sus}',
                     f'{c_max["sustained_fps"] / 60:.2f}x of 60', verdict(c_max['sustained_fps'] >= 60)])
    if c_pace:
        p95 = c_pace['lat_ms']['at_once']['p95']
        light = ''
        if c_light:
            lo = c_light['lat_ms']['at_once']
            st = c_light['lat_ms']['steady']
            light = (f'; at light load ({c_light["rate"] * c_light["bag_fps"]:.1f} fps): p95 {f1(lo["p95"])} ms, '
                     f'p50 {f1(lo["p50"])} ms; in steady state there (images sent after the first JointState came '
                     f'back, {f1(c_light["first_js_s"])} s in): p95 {f1(st["p95"])} ms over {st["n"]} frames')
        rows.append([f'p95 latency to JointState <= 30 ms for frames published at once '
                     f'({c_pace["bag_fps"]:.0f} fps paced)',
                     f'p95 {f1(p95)} ms over {c_pace["lat_ms"]["at_once"]["n"]} frames (p50 '
                     f'{f1(c_pace["lat_ms"]["at_once"]["p50"])}, max {f1(c_pace["lat_ms"]["at_once"]["max"])}){light}',
                     f'{p95 / 30:.2f}x of 30 ms' if p95 else 'n/a', verdict(None if p95 is None else p95 <= 30)])
        st = c_pace['lat_ms']['steady']
        rows.append([f'steady-state p95 latency to JointState <= 50 ms ({c_pace["bag_fps"]:.0f} fps paced; images '
                     f'sent after the first JointState came back, the wait for the first key frame apart)',
                     f'p95 {f1(st["p95"])} ms over {st["n"]} frames (p50 {f1(st["p50"])}, max {f1(st["max"])}); the '
                     f'first JointState after {f1(c_pace["first_js_s"])} s',
                     f'{st["p95"] / 50:.2f}x of 50 ms' if st['p95'] else 'n/a',
                     verdict(None if st['p95'] is None else st['p95'] <= 50)])
        ref = c_light or c_pace
        held = ref['lat_ms']['held']
        lags = [k['confirmed_frame_index'] - k['frame_index'] for k in ref['key_frames']]
        kl = [k['latency_s'] * 1e3 for k in ref['key_frames'] if k['latency_s'] is not None]
        c_ref = by.get(('chain:refined', 'refined'))
        refined = ''
        if c_ref:
            a = c_ref['lat_ms']['all']
            refined = (f'; with the fitter\'s `release: next_key_frame` ({c_ref["name"]}: each frame waits for the '
                       f'key frame after it, phase interpolated) every JointState comes p50 {f1(a["p50"], 0)} ms, '
                       f'p95 {f1(a["p95"], 0)} ms, max {f1(a["max"], 0)} ms after its image '
                       f'({c_ref["joint_states"]} of {c_ref["frames"]})')
        rows.append([f'how late the refined output comes ({ref["name"]})',
                     f'default release (at once): {held["n"]} frames held for the first key frame (latency p50 '
                     f'{f1(held["p50"], 0)} ms, max {f1(held["max"], 0)} ms), every later frame at once, with the '
                     f'factors tuned so far (a key frame\'s searches apply to the frames after it); key frames '
                     f'confirmed {f1(np.mean(lags) if lags else None)} frames '
                     f'(= {f1(np.mean(lags) / ref["bag_fps"] * 1e3 if lags else None, 0)} ms of video) after the '
                     f'event, received {f1(np.median(kl) if kl else None, 0)} ms (median) after its image was sent'
                     f'{refined}', '-', 'reported'])
    # 4. at most linear growth
    pts = []
    for k in plan.lengths:
        o = offline.get(('bundled' if k == 1 else f'walk_x{k}') + ':keyframe')
        if _ok(o):
            pts.append((o['frames_in'], o['cpu_total_s'], o['cpu_ms_per_frame']))
    if len(pts) >= 2:
        x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
        slope = float(np.polyfit(x, y, 1)[0])
        per = ', '.join(f'{n} frames {ms:.1f} ms/frame' for n, _, ms in pts)
        longest = analyses.get(f'walk_x{max(plan.lengths)}:keyframe', {}).get('pass_rqi') or []
        fin = [x for x in longest if x is not None]
        if len(fin) > 1 and min(fin[1:]) < 0.8 * fin[0]:
            per += (f' (caution: the fit does not hold across passes: mean RQI {fin[0]:.2f} in the first, down to '
                    f'{min(fin[1:]):.2f} in later ones, so the longer runs time a failing fit)')
        # At most linear: a pass after the first keeps the build found before, so the cost a frame may fall.
        rows.append(['cost grows at most linearly with sequence length (CPU ~ frames^k, k <= 1.05)',
                     f'{per}; CPU ~ frames^{slope:.2f}',
                     f'last/first ms per frame {pts[-1][2] / pts[0][2]:.2f}x', verdict(slope <= 1.05)])
    return table(['target', 'measured', 'ratio', 'verdict'], rows)


def offline_section(plan, inputs, offline, analyses) -> list[str]:
    L = ['## Offline throughput (`process`, key-frame mode)', '']
    rows = []
    for key, o in offline.items():
        if not key.endswith(':keyframe'):
            continue
        inp = inputs[o['input']]
        if 'error' in o:
            rows.append([inp.title, f'{inp.width}x{inp.height}', inp.frames, 'failed: ' + o['error'][-120:]] + [''] * 10)
            continue
        m = o['ms_per_frame']
        seg = f1(inp.segmenter_cpu_ms, 2) if inp.segmenter_cpu_ms is not None else '-'
        fr = o.get('fitter_renders')
        renders = (f'{fr[1] / max(fr[2], 1):.2f} / {(fr[0] - fr[1]) / max(o["frames_in"], 1):.1f}' if fr else '-')
        rows.append([inp.title, f'{inp.width}x{inp.height}', o['frames_in'], f1(o['fps'], 2), f1(o['wall_s'], 1),
                     f1(m['tracker'], 2), f1(m['keyframes'], 2), f1(m['fitter'], 1), seg, f1(m['other'], 1),
                     f1(o['cpu_ms_per_frame'], 1), renders, f'{o["rss_before_mb"]:.0f} / {o["peak_rss_mb"]:.0f}',
                     f'{o["joint_states"]} / {f1(o["mean_rqi"], 3)}'])
    L += table(['input', 'size', 'frames', 'fps', 'wall s', 'tracker ms/f', 'keyframes ms/f', 'fitter ms/f',
                'segmenter ms/f', 'other ms/f', 'total CPU ms/f', 'fitter renders: a fitted frame / searches a frame',
                'RSS before / peak MiB', 'JointStates / mean RQI'],
               rows)
    L += ['ms/f = CPU milliseconds per input frame. The segmenter runs at import (CASIA only: DAVIS has hand '
          'masks, the synthetic bags exact ones) and is not included in the total. Fitter renders: those of each '
          'fitted frame (its placement on the silhouette and its output mask), and those of the key-frame searches '
          'spread over the input frames (`process` prints both).', '']
    # length
    base = offline.get('bundled:keyframe')
    rows = []
    for k in plan.lengths:
        o = offline.get(('bundled' if k == 1 else f'walk_x{k}') + ':keyframe')
        if not _ok(o) or not _ok(base):
            continue
        a = analyses.get(('bundled' if k == 1 else f'walk_x{k}') + ':keyframe', {})
        pr = a.get('pass_rqi') or []
        passes = ', '.join(f1(x, 2) for x in pr[:6]) + (f', ... ({len(pr)} passes)' if len(pr) > 6 else '')
        rows.append([f'{k}x', o['frames_in'], f1(o['cpu_total_s'], 1), ratio(o['cpu_total_s'], base['cpu_total_s']),
                     f1(o['cpu_ms_per_frame'], 1), ratio(o['cpu_ms_per_frame'], base['cpu_ms_per_frame']),
                     f1(o['ms_per_frame']['fitter'], 1), f1(o['fps'], 2), f'{o["peak_rss_mb"]:.0f}',
                     f'{o["rss_before_mb"]:.0f}', f1(o['mean_rqi'], 3), passes or '-'])
    L += ['### Sequence length', '',
          '1x is the bundled bag; the longer ones continue the same walk back and forth across the view (see '
          'Inputs), so every frame shows the walker whole. The last column shows whether the fit holds pass after '
          'pass (the accuracy table below has the joint errors).', '']
    L += table(['length', 'frames', 'CPU s', 'CPU vs 1x', 'CPU ms/frame', 'ms/frame vs 1x', 'fitter ms/frame', 'fps',
                'peak RSS MiB', 'RSS before MiB', 'mean RQI', 'mean RQI per pass'], rows)
    # resolution
    rows = []
    for name in ['bundled'] + [f'bundled_{w}x{h}' for w, h in plan.sizes]:
        o = offline.get(f'{name}:keyframe')
        if not _ok(o) or not _ok(base):
            continue
        inp = inputs[name]
        mpx = inp.width * inp.height / 1e6
        rows.append([f'{inp.width}x{inp.height}', f'{mpx:.3f}', ratio(mpx, inputs['bundled'].width * inputs['bundled'].height / 1e6),
                     f1(o['ms_per_frame']['tracker'], 2), f1(o['ms_per_frame']['fitter'], 1), f1(o['cpu_ms_per_frame'], 1),
                     ratio(o['cpu_ms_per_frame'], base['cpu_ms_per_frame']), f1(o['fps'], 2), f'{o["peak_rss_mb"]:.0f}'])
    L += ['### Resolution (the bundled sequence upscaled)', '']
    L += table(['size', 'Mpx', 'pixels vs 320x240', 'tracker ms/f', 'fitter ms/f', 'CPU ms/f', 'CPU vs 320x240', 'fps',
                'peak RSS MiB'], rows)
    # accuracy
    rows = []
    for key, a in analyses.items():
        if key.startswith('_') or 'kf_eval' not in a:
            continue
        name, mode = key.split(':')
        ev = a['kf_eval']
        r = a.get('rmse_deg')
        rows.append([inputs[name].title, mode,
                     ' / '.join(f1(r[k]) for k in ('l_p_hip', 'r_p_hip', 'l_knee', 'r_knee')) if r else '-',
                     ' / '.join(f1(r[k]) for k in ('l_p_shoulder', 'r_p_shoulder', 'l_elbow', 'r_elbow')) if r else '-',
                     a['kf_truth_kind'], f'{ev["hits"]}/{len(ev["truth"])}',
                     f1(ev['precision'], 2), f1(ev['mean_abs_err'], 2),
                     f1(np.mean(a['key_frame_lags']) if a['key_frame_lags'] else None)])
    L += ['### Accuracy of these runs', '']
    L += table(['input', 'mode', 'RMSE deg hips L/R, knees L/R', 'RMSE deg shoulders L/R, elbows L/R',
                'key frames vs', 'found', 'precision', 'mean abs offset (frames)', 'confirmation lag (frames)'], rows)
    return L


def baseline_section(inputs, offline, analyses, mp, mp_note, mpa) -> list[str]:
    L = ['## Baselines, same run', '', '### Per-frame fitting (`gait_fitter` `mode: per_frame`)', '']
    rows = []
    for n in ('bundled', 'casia', 'davis'):
        k, p = offline.get(f'{n}:keyframe'), offline.get(f'{n}:per_frame')
        if not (_ok(k) and _ok(p)):
            continue
        ek = hip_knee_mean(analyses.get(f'{n}:keyframe', {}).get('rmse_deg'))
        ep = hip_knee_mean(analyses.get(f'{n}:per_frame', {}).get('rmse_deg'))
        rows.append([inputs[n].title, f1(k['ms_per_frame']['fitter'], 1), f1(p['ms_per_frame']['fitter'], 1),
                     ratio(p['ms_per_frame']['fitter'], k['ms_per_frame']['fitter']),
                     f1(k['cpu_ms_per_frame'], 1), f1(p['cpu_ms_per_frame'], 1),
                     f'{f1(k["fps"], 2)} / {f1(p["fps"], 2)}', f'{f1(ek)} / {f1(ep)}',
                     f'{f1(k["mean_rqi"], 3)} / {f1(p["mean_rqi"], 3)}'])
    L += table(['input', 'key-frame fitter ms/f', 'per-frame fitter ms/f', 'per-frame / key-frame',
                'key-frame total ms/f', 'per-frame total ms/f', 'fps key-frame / per-frame',
                'hip+knee RMSE deg key-frame / per-frame', 'mean RQI key-frame / per-frame'], rows)
    L += ['### MediaPipe Pose (0.10.21, `model_complexity=1`)', '']
    if not mpa:
        L += [f'Not run: {mp_note}', '']
        return L
    rows = []
    for n, m in mpa.items():
        o = offline.get(f'{n}:keyframe')
        inp = inputs[n]
        rows.append([inp.title, f'{inp.width}x{inp.height}', m['n_frames'], f'{m["detected"]}',
                     f1(m['fps'], 1), f1(m['cpu_ms_per_frame'], 1), f1(o['fps'], 2) if _ok(o) else 'n/a',
                     ratio(o['fps'], m['fps']) if _ok(o) else 'n/a',
                     f1(o['cpu_ms_per_frame'], 1) if _ok(o) else 'n/a',
                     ratio(m['cpu_ms_per_frame'], o['cpu_ms_per_frame']) if _ok(o) else 'n/a'])
    L += table(['input', 'size', 'frames', 'person found', 'MediaPipe fps', 'MediaPipe CPU ms/f', '`process` fps',
                '`process` / MediaPipe fps', '`process` CPU ms/f', 'MediaPipe / `process` CPU'], rows)
    L += [f'MediaPipe process peak RSS {mp["peak_rss_mb"]:.0f} MiB (all sequences). Its fps excludes decoding '
          '(frames preloaded); `process` fps includes its bag I/O.', '']
    rows = []
    for n, m in mpa.items():
        def fmt(d):
            return ' / '.join(f1(d[k]) for k in HIP_KNEE) if d else '-'
        a = analyses.get(f'{n}:keyframe', {})
        p = analyses.get(f'{n}:per_frame', {})
        ours_gt = {k: a['rmse_deg'][k] for k in HIP_KNEE} if a.get('rmse_deg') else None
        pf_gt = {k: p['rmse_deg'][k] for k in HIP_KNEE} if p.get('rmse_deg') else None
        rows.append([inputs[n].title, fmt(m.get('rmse_vs_gt')), fmt(m.get('rmse_vs_gt_per_frame_lr')), fmt(ours_gt),
                     fmt(pf_gt), fmt(m.get('rmse_vs_keyframe')), fmt(m.get('rmse_vs_per_frame'))])
    L += ['Sagittal hip and knee angles (RMSE, degrees; L hip / R hip / L knee / R knee, the better global left/right '
          'assignment; "per-frame L/R" lets MediaPipe have the better assignment at every frame, an upper bound on '
          'its accuracy):', '']
    L += table(['input', 'MediaPipe vs ground truth', 'MediaPipe vs ground truth, per-frame L/R',
                'ours (key-frame) vs ground truth', 'per-frame fit vs ground truth', 'MediaPipe vs ours (key-frame)',
                'MediaPipe vs per-frame fit'], rows)
    rows = []
    for n, m in mpa.items():
        a = analyses.get(f'{n}:keyframe')
        if 'kf_eval' not in m or a is None or 'kf_eval' not in a:
            continue
        for who, ev in (('ours (`gait_keyframes`)', a['kf_eval']), ('MediaPipe ankle separation', m['kf_eval'])):
            rows.append([inputs[n].title, a['kf_truth_kind'], who, f'{ev["hits"]}/{len(ev["truth"])}',
                         f1(ev['recall'], 2), f1(ev['precision'], 2), f1(ev['mean_abs_err'], 2),
                         ', '.join(map(str, ev['found']))])
        rows.append([inputs[n].title, a['kf_truth_kind'], 'truth', '', '', '', '', ', '.join(map(str, a['kf_eval']['truth']))])
    L += [f'Key-frame (double support) detection, within +-{KEY_FRAME_TOL} frames:', '']
    L += table(['input', 'truth', 'detector', 'found', 'recall', 'precision', 'mean abs offset', 'frames'], rows)
    return L


def live_section(inputs, live) -> list[str]:
    from gait_eval.bench_live import QOS_TEXT

    inp = inputs['live720']
    L = ['## Live chain over DDS', '',
         f'Input: {inp.title}, {inp.frames} frames ({inp.source}). Three processes each run; see "How it was '
         'measured". The "sustained" runs play a longer walk of the same walker at 720x480 rgb8 (walking back and '
         'forth across the view) faster than the chain answers, for a rate that the first key frame\'s hold does '
         'not dominate.', '']
    rows = []
    for r in live:
        la, lo, lh, ls_ = r['lat_ms']['all'], r['lat_ms']['at_once'], r['lat_ms']['held'], r['lat_ms']['steady']
        cpu = ', '.join(f'{k} {v:.1f}' for k, v in r['cpu_ms_per_frame'].items())
        pct_ = ', '.join(f'{k} {v:.0f}%' for k, v in r['cpu_pct'].items())
        rss = ', '.join(f'{k} {v:.0f}' for k, v in r['peak_rss_mb'].items())
        rows.append([r['name'], r['frames'], r['statuses'], r['joint_states'], f'{r["dropped"]} ({r["shed"]} / {r["lost"]})',
                     ', '.join(f'{k} {v}' for k, v in sorted(r['outcomes'].items())) or '-',
                     f1(r['sustained_fps'], 1), f1(r['answered_fps'], 1), f1(r['play_s'], 2),
                     f'{f1(la["p50"])} / {f1(la["p95"])} / {f1(la["max"])}',
                     f'{f1(lo["p50"])} / {f1(lo["p95"])} / {f1(lo["max"])} ({lo["n"]})',
                     f'{f1(lh["p50"], 0)} / {f1(lh["max"], 0)} ({lh["n"]})' if lh['n'] else '-',
                     f'{f1(ls_["p50"])} / {f1(ls_["p95"])} / {f1(ls_["max"])} ({ls_["n"]})' if ls_['n'] else '-',
                     f1(r['first_js_s'], 2),
                     cpu, pct_, rss, f'{r["bench_cpu_s"]:.1f}',
                     '; '.join(x for x in (r['error'], f'lost frames {r["lost_indices"]}' if r['lost_indices'] else '')
                               if x)])
    L += table(['run', 'images sent', 'statuses', 'JointStates', 'dropped (shed / lost)', 'outcomes',
                'sustained fps (JointStates)', 'answered fps (statuses)', 'send s',
                'latency ms p50/p95/max (all)', 'latency ms p50/p95/max (at once, n)', 'held ms p50/max (n)',
                'latency ms p50/p95/max (steady state, n)', 'first JointState after s', 'CPU ms/frame per node', 'CPU % of a core', 'peak RSS MiB per node', 'bench process CPU s', 'note'],
               rows)
    by = {(r['kind'], r['role']): r for r in live}
    lines = []
    for role in ('paced', 'max'):
        c, t = by.get(('chain', role)), by.get(('relay:chain', role))
        if c and t:
            lines.append(f'- {"paced" if role == "paced" else "unpaced"}: chain {c["sustained_fps"]:.1f} fps vs '
                         f'transport alone {t["sustained_fps"]:.1f} fps ({ratio(c["sustained_fps"], t["sustained_fps"])} '
                         f'of the transport\'s rate); p95 latency (at once) {f1(c["lat_ms"]["at_once"]["p95"])} ms vs '
                         f'{f1(t["lat_ms"]["at_once"]["p95"])} ms '
                         f'({ratio(c["lat_ms"]["at_once"]["p95"], t["lat_ms"]["at_once"]["p95"])}).')
    L += ['How close the chain is to the transport\'s limit (relay:chain = the same three processes, topology, QoS '
          'and player, doing no work):', '']
    L += lines + ['']
    L += ['QoS and transport used:', '']
    L += table(['link', 'QoS'], [list(x) for x in QOS_TEXT] + [
        ['transport', 'rmw_fastrtps_cpp with Fast DDS\'s default transports (no XML profile), '
                      '`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, a private `ROS_DOMAIN_ID` per run']])
    return L


# ------------------------------------------------------------------------------------------------------
# main
# ------------------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bench', description=__doc__.split('\n\n')[0])
    ap.add_argument('--quick', action='store_true', help='shorter inputs and fewer runs (a few minutes)')
    ap.add_argument('--out', default=str(ROOT / 'docs'), help='where benchmarks.md and bench/*.png go')
    ap.add_argument('--work', default=str(ROOT / 'out' / 'bench'), help='intermediate bags, frames, logs')
    ap.add_argument('--data', default=None, help='real walking data, read only (default: $GAIT_DATA, else ../shared/data)')
    ap.add_argument('--worker', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return _worker(args.worker)
    plan = QUICK if args.quick else FULL
    out_dir, work, data = Path(args.out), Path(args.work), data_root(args.data)
    work.mkdir(parents=True, exist_ok=True)
    log = Log()
    machine = machine_info()
    log(f'{"quick" if plan.quick else "full"} run on {machine["cpu"]} x{machine["cpu_count"]}, '
        f'commit {machine["git_commit"]}, load {machine["loadavg_start"]}')

    log.section('inputs')
    inputs, skipped = prepare_inputs(plan, work, data, log)

    order = ['bundled', 'casia', 'davis'] + [n for n in inputs if n.startswith(('walk_', 'bundled_'))]
    if plan.live_offline:
        order.append('live720')
    trials: dict[str, list[dict]] = {}
    passes, mp_note = [], ''
    for r in range(plan.rounds):
        sfx = '' if r == 0 else f'_r{r + 1}'
        log.section('offline' if plan.rounds == 1 else f'offline, round {r + 1} of {plan.rounds}')
        for n in order:
            if n in inputs:
                trials.setdefault(f'{n}:keyframe', []).append(
                    run_offline(work, f'{n}_keyframe{sfx}', inputs[n], 'keyframe', log))
        for n in plan.per_frame:
            if n in inputs:
                trials.setdefault(f'{n}:per_frame', []).append(
                    run_offline(work, f'{n}_per_frame{sfx}', inputs[n], 'per_frame', log))
        log.section('mediapipe' if plan.rounds == 1 else f'mediapipe, round {r + 1} of {plan.rounds}')
        mp_r, note = run_mediapipe(work, inputs, log, tag=sfx, export=r == 0)
        if mp_r is None:
            mp_note = mp_note or note
            log(note)
        else:
            passes.append(mp_r)
    offline = {k: best_round(v) for k, v in trials.items()}
    gt_cache: dict = {}
    analyses: dict[str, dict] = {}
    for key, o in offline.items():
        if _ok(o):
            analyses[key] = analyse_run(o, inputs[o['input']], gt_cache)
    analyses['_gt'] = {n: g['poses'] for n, g in gt_cache.items()}
    analyses['_gt_kf'] = {n: g['key_frames'] for n, g in gt_cache.items()}

    mp = merge_mediapipe(passes)
    mpa = analyse_mediapipe(mp, inputs, analyses, gt_cache) if mp else {}

    log.section('live')
    live = run_live_suite(work, inputs['live720'], log, plan)

    log.section('plots')
    bench_dir = out_dir / 'bench'
    bench_dir.mkdir(parents=True, exist_ok=True)
    # Only this bench's own plots are replaced: docs/bench/ also holds other benchmarks' figures.
    for old in [*bench_dir.glob('joint_curves_*.png'), *(bench_dir / n for n in OWN_PLOTS)]:
        old.unlink(missing_ok=True)
    data_ = plot_data(inputs, offline, analyses, mpa, live, plan)
    plots, mpl_version, plot_note = make_plots(work, bench_dir, data_)
    if plot_note:
        log(plot_note)
    overlay_ok = overlay_strip(inputs, offline, analyses, bench_dir / 'overlay_strip.png')
    data_overlay = work / 'overlay_strip_data.png'
    if overlay_strip(inputs, offline, analyses, data_overlay, seqs=OVERLAY_DATA):
        log(f'overlays on the CASIA-B / DAVIS frames (not for committing): {data_overlay}')
    log(f'plots: {", ".join(plots + (["overlay_strip.png"] if overlay_ok else []))}')
    log.section('')
    report = out_dir / 'benchmarks.md'
    write_report(report, plan=plan, machine=machine, log=log, inputs=inputs, skipped=skipped, offline=offline,
                 analyses=analyses, mp=mp, mp_note=mp_note, mpa=mpa, live=live, plots=plots, plot_note=plot_note,
                 mpl_version=mpl_version, overlay_ok=overlay_ok)
    raw = {'plan': plan.__dict__, 'machine': machine, 'offline': offline, 'mediapipe': {
        n: {k: v for k, v in m.items() if k != 'series'} for n, m in mpa.items()},
        'live': [{k: v for k, v in r.items() if k not in ('lat_all_ms', 'lat_once_ms', 'latencies')} for r in live],
        'analyses': {k: {kk: vv for kk, vv in a.items() if kk not in ('poses', 'stamp_to_index')}
                     for k, a in analyses.items() if not k.startswith('_')},
        'sections': log.sections}
    (work / 'results.json').write_text(json.dumps(_clean(raw), indent=1, default=str))
    log(f'wrote {report} and {bench_dir}/ in {log.elapsed / 60:.1f} min')
    return 0


if __name__ == '__main__':
    sys.exit(main())
