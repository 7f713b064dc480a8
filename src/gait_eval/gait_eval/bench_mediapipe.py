#!/usr/bin/env python3
"""MediaPipe Pose on image sequences, for `make bench` (runs in .bench-venv: mediapipe 0.10.21, numpy<2; no ROS).

    .bench-venv/bin/python src/gait_eval/gait_eval/bench_mediapipe.py --out mp.json NAME=DIR_OR_VIDEO [NAME=DIR_OR_VIDEO ...]

Each input is a directory of PNG/JPEG frames (natural name order: ``2.png`` before ``10.png``) or a video
file. All frames of a sequence are decoded into memory first, so the timing covers MediaPipe alone:
colour conversion (BGR -> RGB) and ``Pose.process`` per frame, in video mode (``static_image_mode=False``,
landmark tracking between frames), ``model_complexity=1`` (the model the wheel ships). A fresh ``Pose``
per sequence; its construction (graph and model load) is timed separately as ``init_s``.

Writes JSON: versions, and per sequence the frame size, wall and CPU time of the loop (CPU includes
MediaPipe's worker threads), per-frame wall times, and the 33 landmarks of every frame in pixels
(``[x, y, z, visibility]``; ``null`` where no person was found).
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import resource
import sys
import time
from pathlib import Path

IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp')


def natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r'(\d+)', path.name)]


def read_frames(path: Path) -> list:
    import cv2

    if path.is_dir():
        files = sorted((f for f in path.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES), key=natural_key)
        frames = [cv2.imread(str(f), cv2.IMREAD_COLOR) for f in files]
        bad = [f.name for f, img in zip(files, frames, strict=True) if img is None]
        if bad:
            raise SystemExit(f'bench_mediapipe: cannot read {", ".join(bad[:5])} in {path}')
        return frames
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise SystemExit(f'bench_mediapipe: cannot open {path} (neither a directory nor a video)')
    frames = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        frames.append(img)
    cap.release()
    return frames


def peak_rss_mb() -> float:
    """VmHWM of this process image (ru_maxrss would include the parent's peak: it survives fork + exec)."""
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_sequence(name: str, path: Path) -> dict:
    import cv2
    import mediapipe as mp

    t0 = time.perf_counter()
    frames = read_frames(path)
    load_s = time.perf_counter() - t0
    if not frames:
        return {'name': name, 'path': str(path), 'n_frames': 0, 'error': 'no frames'}
    h, w = frames[0].shape[:2]
    t0 = time.perf_counter()
    pose = mp.solutions.pose.Pose(static_image_mode=False, model_complexity=1, enable_segmentation=False,
                                  min_detection_confidence=0.5, min_tracking_confidence=0.5)
    init_s = time.perf_counter() - t0
    landmarks: list[list[list[float]] | None] = []
    frame_s: list[float] = []
    w0, c0 = time.perf_counter(), time.process_time()
    for img in frames:
        t = time.perf_counter()
        res = pose.process(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        frame_s.append(time.perf_counter() - t)
        if res.pose_landmarks is None:
            landmarks.append(None)
        else:
            landmarks.append([[round(p.x * w, 2), round(p.y * h, 2), round(p.z, 4), round(p.visibility, 3)]
                              for p in res.pose_landmarks.landmark])
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    pose.close()
    n = len(frames)
    return {'name': name, 'path': str(path), 'width': w, 'height': h, 'n_frames': n, 'load_s': load_s,
            'init_s': init_s, 'wall_s': wall, 'cpu_s': cpu, 'fps': n / wall if wall > 0 else None,
            'cpu_ms_per_frame': 1e3 * cpu / n, 'frame_s': [round(x, 5) for x in frame_s],
            'detected': sum(lm is not None for lm in landmarks), 'landmarks': landmarks}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('inputs', nargs='+', metavar='NAME=PATH', help='a sequence: a frame directory or a video')
    ap.add_argument('--out', required=True, help='JSON output file')
    args = ap.parse_args(argv)
    import cv2
    import mediapipe as mp
    import numpy as np

    sequences: list[dict] = []
    out: dict[str, object] = {
        'versions': {'mediapipe': mp.__version__, 'numpy': np.__version__, 'cv2': cv2.__version__,
                     'python': platform.python_version()},
        'settings': {'model_complexity': 1, 'static_image_mode': False, 'min_detection_confidence': 0.5,
                     'min_tracking_confidence': 0.5},
        'sequences': sequences}
    for item in args.inputs:
        name, sep, path = item.partition('=')
        if not sep:
            name, path = Path(item).stem, item
        seq = run_sequence(name, Path(path))
        sequences.append(seq)
        fps = seq.get('fps')
        print(f'bench_mediapipe: {name}: {seq["n_frames"]} frames, '
              f'{fps:.1f} fps, detected {seq.get("detected", 0)}' if fps else f'bench_mediapipe: {name}: no frames',
              file=sys.stderr)
    out['peak_rss_mb'] = peak_rss_mb()
    Path(args.out).write_text(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
