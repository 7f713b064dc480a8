"""Passes on real mocap: `python -m gait_eval.bench_passes [--data DIR] [--work DIR] [--walks A,B] [--modes M,N] [-p K=V ...]`.

Each walk of ``DATA/mocap_renders`` (real mocap of other people, drawn by someone else's renderer) is imported
and then played there and back: the frames as they are, then the same frames mirrored left-right (the walker
comes back the other way, with the camera's principal point mirrored too), stamps continuing. The fitter sees a
turn between the two passes. ``process`` runs on it under each ``later_passes`` mode (each with the ``-p``
overrides) and untuned (``process --prior-only``, the reference), and the hip+knee RMSE of each pass against the
walk's own joint angles is reported (the mirrored pass's left and right swap; each pass is scored under the better
of the two labellings, as the other benches do), with the fitter's renders and CPU seconds. Figures only; needs the shared data (exits 0 saying so without it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

#: The fitter's ``later_passes`` modes compared.
MODES = ('search', 'factors', 'keep')
#: Topics of an imported walk that are mirrored for the way back.
IMAGE_TOPICS = ('/camera/image_raw', '/camera/mask')
INFO_TOPIC = '/camera/camera_info'


def _mirror(msg, msgtype: str):
    """The message mirrored left-right (images and masks flipped, the camera's principal point mirrored)."""
    if msgtype == 'sensor_msgs/msg/Image':
        from gait_common.images import SUPPORTED_ENCODINGS

        ch = SUPPORTED_ENCODINGS.get(msg.encoding.lower())
        if ch is None:
            msg_ = f'cannot mirror an image of encoding {msg.encoding!r}'
            raise ValueError(msg_)
        rows = np.frombuffer(memoryview(msg.data), np.uint8).reshape(msg.height, msg.step)[:, :msg.width * ch]
        flipped = rows.reshape(msg.height, msg.width, ch)[:, ::-1].reshape(msg.height, msg.width * ch)
        msg.step = msg.width * ch
        msg.data = np.ascontiguousarray(flipped).tobytes()
    elif msgtype == 'sensor_msgs/msg/CameraInfo':
        k, p = list(msg.k), list(msg.p)
        k[2] = msg.width - k[2]
        p[2] = msg.width - p[2]
        msg.k, msg.p = k, p
    return msg


def there_and_back(in_bag: Path, out_bag: Path) -> int:
    """Write ``in_bag`` followed by its mirror image (stamps continuing) to ``out_bag``; returns the frames of one
    way."""
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import BagWriter, read_raw, ros_message_class, serialize_cdr
    from gait_common.msgconv import set_stamp, stamp_to_ns

    msgs = list(read_raw(in_bag))
    stamps = sorted({t for _, _, t, _ in msgs})
    if len(stamps) < 2:
        msg_ = f'{in_bag}: fewer than two stamps'
        raise ValueError(msg_)
    shift = stamps[-1] - stamps[0] + (stamps[1] - stamps[0])
    n = sum(1 for topic, *_ in msgs if topic == IMAGE_TOPICS[0])
    with BagWriter(out_bag, overwrite=True) as w:
        for topic, msgtype, t, raw in msgs:
            w.write(topic, msgtype, t, raw)
        for topic, msgtype, t, raw in msgs:
            m = deserialize_message(raw, ros_message_class(msgtype))
            if topic in (*IMAGE_TOPICS, INFO_TOPIC):
                m = _mirror(m, msgtype)
            if hasattr(m, 'header'):
                set_stamp(m.header.stamp, stamp_to_ns(m.header.stamp) + shift)
            w.write(topic, msgtype, t + shift, serialize_cdr(m, msgtype))
    return n


def pass_errors(poses: dict[int, np.ndarray], truth: np.ndarray, n: int) -> list[float]:
    """Hip+knee RMSE (deg) of each way: frames ``0..n-1`` against ``truth`` (``(n, 8)``, rad), ``n..2n-1`` against it
    again, each scored by :func:`gait_eval.fit_score.score_poses` (left/right resolved per way)."""
    from gait_eval.fit_score import score_poses

    out = []
    for k in range(2):
        pred = np.full((n, 8), np.nan)
        for i in range(n):
            if i + k * n in poses:
                pred[i] = poses[i + k * n][4:12]
        out.append(float(score_poses(pred, truth[:n])['hip_knee']))
    return out


def main(argv: list[str] | None = None) -> int:
    from gait_bringup.pipeline import load_params
    from gait_bringup.process import process_bag
    from gait_eval import bench_fitting, fit_score
    from gait_eval.bench_stages import with_fitter_overrides
    from gait_eval.paths import data_root

    ap = argparse.ArgumentParser(prog='bench_passes', description=__doc__.splitlines()[0])
    ap.add_argument('--data', default=None, help='the shared data (default: $GAIT_DATA, else ../shared/data)')
    ap.add_argument('--work', default='out/bench_passes', help='imported and there-and-back bags, outputs')
    ap.add_argument('--walks', default='', help='comma-separated names of the walks to run (default: all)')
    ap.add_argument('--modes', default=','.join(MODES), help=f'comma-separated later_passes modes (default: {",".join(MODES)})')
    ap.add_argument('-p', '--param', action='append', default=[], metavar='KEY=VALUE',
                    help='a fitter parameter override for both runs (repeatable)')
    args = ap.parse_args(argv)
    modes = [m for m in args.modes.split(',') if m]
    if not modes or any(m not in MODES for m in modes):
        ap.error(f'--modes: each of {", ".join(MODES)}, got {args.modes!r}')
    data = data_root(args.data)
    seqs, _ = bench_fitting.find_sequences(data)
    seqs = [s for s in seqs if s.group == 'mocap' and s.has_angles]
    if args.walks:
        seqs = [s for s in seqs if s.name in args.walks.split(',')]
    if not seqs:
        print(f'no mocap_renders walks under {data}: nothing to measure')
        return 0
    base = with_fitter_overrides(load_params(), args.param, ap)
    work = Path(args.work)
    print('| walk | frames a way | later_passes | hip+knee there / back (deg) | renders | CPU s |')
    print('|---|---|---|---|---|---|')
    for s in seqs:
        prep = bench_fitting.prepare(s, work)
        both = work / s.name / 'there_and_back'
        n = there_and_back(Path(prep['in_bag']), both)
        truth = fit_score.load_ground_truth(Path(prep['folder']) / 'gt.json').angles
        for mode in (*modes, 'prior'):  # 'prior': the untuned reference (process --prior-only) beside them
            params = {k: dict(v) for k, v in base.items()}
            if mode != 'prior':
                params.setdefault('gait_fitter', {})['later_passes'] = mode
            out = work / s.name / f'out-{mode}'
            c0 = time.process_time()
            summary, _ = process_bag(both, out, params=params, overwrite=True, prior_only=mode == 'prior')
            cpu = time.process_time() - c0
            e = pass_errors(fit_score.read_output(out).poses, truth, n)
            renders = summary.fitter_renders[0] if summary.fitter_renders else 0
            print(f'| {s.name} | {n} | {mode} | {e[0]:.2f} / {e[1]:.2f} | {renders} | {cpu:.1f} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
