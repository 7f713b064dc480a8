"""`ros2 run gait_bringup process IN_BAG -o OUT_BAG`: the whole chain offline, deterministic, no DDS.

Several bags, or a folder of bags: ``process BAG_OR_FOLDER... -o OUT_DIR [--jobs N]`` writes each bag's output
to ``OUT_DIR/NAME`` (and its log to ``OUT_DIR/NAME.log``), one child process per bag, N at a time; a bag that
fails does not stop the others (:mod:`gait_bringup.batch`)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

from gait_bringup.bagio import BagError, BagWriter, ReadReport, read_raw, ros_message_class
from gait_bringup.pipeline import Pipeline, load_params
from gait_bringup.summary import RunSummary
from gait_common import names
from gait_common.errors import ConfigError
from gait_fitter.fitting import OFFLINE_OVERRIDES


class Progress:
    """A one-line progress bar on stderr (only when it is a terminal, or when forced)."""

    def __init__(self, total: int | None, *, enabled: bool, unit: str = 'frames') -> None:
        self.total, self.enabled, self.n, self._last, self.unit = total, enabled, 0, 0.0, unit
        self.note = ''

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if self.enabled and now - self._last > 0.2:
            self._last = now
            self._draw()

    def _draw(self) -> None:
        if self.total:
            frac = min(1.0, self.n / self.total)
            bar = '#' * int(30 * frac)
            sys.stderr.write(f'\rprocess [{bar:<30}] {self.n}/{self.total} {self.unit}{self.note}')
        else:
            sys.stderr.write(f'\rprocess {self.n} {self.unit}{self.note}')
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            self._draw()
            sys.stderr.write('\n')


#: Fitter parameters of the offline path unless the parameters file sets them: the whole sequence is used
#: (``gait_fitter.fitting.OFFLINE_OVERRIDES``: frames held to the end, factors searched once over all of it,
#: no per-step search budget, key instants refined).
OFFLINE_FITTER_DEFAULTS = OFFLINE_OVERRIDES


def count_frames(path, topic: str) -> int:
    return sum(1 for t, *_ in read_raw(path, topics=[topic]))


class _StopOnSigint:
    """Ctrl-C (SIGINT) asks the read loop to stop at the next message, so the frames read so far are finished
    and the output bag is closed properly; a second Ctrl-C interrupts at once. Only in the main thread (a
    signal handler cannot be set elsewhere); elsewhere SIGINT keeps its default behaviour."""

    def __init__(self) -> None:
        self.requested = False
        self._old: Callable[[int, FrameType | None], Any] | int | None = None  # as signal.signal returns it

    def _handler(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print('process: interrupted; finishing the frames read so far (Ctrl-C again to stop at once)',
              file=sys.stderr)

    def __enter__(self) -> _StopOnSigint:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def process_bag(in_bag, out_bag, *, params=None, image_topic=names.TOPIC_IMAGE, mask_topic=names.TOPIC_MASK,
                info_topic=names.TOPIC_CAMERA_INFO, overwrite=False, progress=False,
                online=False, prior_only=False) -> tuple[RunSummary, ReadReport]:
    """Run the pipeline over ``in_bag`` and write every output topic to ``out_bag`` (MCAP rosbag2).

    ``online=False`` (default) applies :data:`OFFLINE_FITTER_DEFAULTS` under the given fitter parameters;
    ``online=True`` runs the fitter exactly as the live node does (same outputs as the live chain).
    ``prior_only=True`` sets the fitter's ``prior_only`` (whatever the parameters say): the same pipeline with
    kappa, the knee / shoulder / elbow / width factors and the shoulder offset held at their prior, the
    untuned reference of a tuned run.
    """
    from rclpy.serialization import deserialize_message

    params = dict(params if params is not None else load_params())
    if not online:
        # Offline the whole sequence is there: the fitter uses all of it (see OFFLINE_FITTER_DEFAULTS), unless
        # the parameters file says otherwise.
        params['gait_fitter'] = {**OFFLINE_FITTER_DEFAULTS, **params.get('gait_fitter', {})}
    if prior_only:
        params['gait_fitter'] = {**params.get('gait_fitter', {}), 'prior_only': True}
    pipeline = Pipeline(params)
    summary = RunSummary()
    report = ReadReport()
    topics = {'/' + image_topic.lstrip('/'): 'image', '/' + mask_topic.lstrip('/'): 'mask',
              '/' + info_topic.lstrip('/'): 'info'}
    bar = Progress(count_frames(in_bag, image_topic) if progress else None, enabled=progress)
    expected = {'image': 'sensor_msgs/msg/Image', 'mask': 'sensor_msgs/msg/Image', 'info': 'sensor_msgs/msg/CameraInfo'}
    wrong_type: dict[tuple[str, str], int] = {}
    decode_errors: dict[tuple[str, str], int] = {}
    t0 = time.perf_counter()
    with _StopOnSigint() as stop, BagWriter(out_bag, overwrite=overwrite) as writer:
        last_t = [0]

        def emit(outputs):
            for topic, msg in outputs:
                header = getattr(msg, 'header', None)
                if header is None and getattr(msg, 'markers', None):
                    header = msg.markers[0].header
                if header is not None:
                    last_t[0] = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
                writer.write_ros(topic, msg, last_t[0])
                summary.add(topic, msg)

        for topic, msgtype, _t, raw in read_raw(in_bag, topics=list(topics), report=report):
            if stop.requested:
                summary.interrupted = True
                break
            kind = topics['/' + topic.lstrip('/')]
            if msgtype != expected[kind]:
                wrong_type[(topic, msgtype)] = wrong_type.get((topic, msgtype), 0) + 1
                continue
            try:
                msg = deserialize_message(raw, ros_message_class(msgtype))
            except Exception:  # noqa: BLE001 - a bad record is reported, not fatal
                decode_errors[(topic, msgtype)] = decode_errors.get((topic, msgtype), 0) + 1
                continue
            if kind == 'image':
                if summary.frames_in == 0:
                    last_t[0] = _t
                    emit([(names.TOPIC_ROBOT_DESCRIPTION, pipeline.robot_description())])
                summary.frames_in += 1
                bar.update()
                emit(pipeline.on_image(msg))
            elif kind == 'mask':
                emit(pipeline.on_mask(msg))
            else:
                emit(pipeline.on_camera_info(msg))
        emit(pipeline.finish())
    summary.interrupted = stop.requested  # (also when Ctrl-C came after the last message was read)
    for (topic, msgtype), n in wrong_type.items():
        report.errors.append(f'{topic}: {n} messages of type {msgtype} skipped '
                             f'(expected {expected[topics["/" + topic.lstrip("/")]]})')
    for (topic, msgtype), n in decode_errors.items():
        report.errors.append(f'{topic}: {n} {msgtype} messages could not be decoded; skipped')
    bar.close()
    summary.wall_s = time.perf_counter() - t0
    summary.stage_cpu_s = pipeline.times
    summary.fitter_renders = pipeline.fitter_renders()
    return summary, report


def _is_single_bag(path: str) -> bool:
    """True unless ``path`` is a folder of bags (a directory without ``metadata.yaml`` that holds bags)."""
    from gait_bringup.batch import is_bag

    p = Path(path)
    return not p.is_dir() or is_bag(p) or not any(is_bag(q) for q in p.iterdir())


def _batch(args, inputs: list[str]) -> int:
    """Several bags (or folders of bags): one child ``process`` per bag, ``--jobs`` at a time."""
    from gait_bringup.batch import expand_inputs, run_batch

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        print(f'process: error: with several bags -o must be a folder; {out} is a file', file=sys.stderr)
        return 2
    try:
        bags = expand_inputs(inputs)
    except BagError as err:
        print(f'process: error: {err}', file=sys.stderr)
        return 2
    child = ['--image-topic', args.image_topic, '--mask-topic', args.mask_topic,
             '--camera-info-topic', args.camera_info_topic]
    child += ['--params', str(Path(args.params).resolve())] if args.params else []
    child += [flag for flag, on in (('--overwrite', args.overwrite), ('--online', args.online),
                                    ('--prior-only', args.prior_only)) if on]
    bar = Progress(len(bags), enabled=not args.no_progress and sys.stderr.isatty(), unit='bags')
    failed: list[str] = []

    def done(run, n_done: int, total: int) -> None:
        if not run.ok:
            failed.append(run.bag.name)
        bar.note = f', {len(failed)} failed' if failed else ''
        bar.update()

    print(f'process: {len(bags)} bags -> {out}/, {args.jobs} at a time', file=sys.stderr)
    try:
        runs = run_batch(bags, out, child, jobs=args.jobs, on_done=done)
    except KeyboardInterrupt:
        bar.close()
        print(f'process: interrupted; the bags finished so far are in {out}', file=sys.stderr)
        return 130
    bar.close()
    for r in runs:
        frames = f'{r.frames} frames' if r.frames is not None else 'frames unknown'
        if r.ok:
            print(f'ok      {r.bag}  ->  {r.output}  ({frames}, {r.wall_s:.1f} s)')
        else:
            print(f'FAILED  {r.bag}  (exit {r.returncode}): {r.error}  [log: {r.log}]')
    n_ok = sum(r.ok for r in runs)
    print(f'process: {n_ok} of {len(runs)} bags processed' + (f', {len(runs) - n_ok} failed' if n_ok < len(runs) else ''))
    return 0 if n_ok == len(runs) else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='process', description=__doc__)
    ap.add_argument('in_bag', nargs='+',
                    help='input: a rosbag2 directory (MCAP) or a bare .mcap file; several of them, or a folder of '
                         'them, are processed one child process per bag into the -o folder')
    ap.add_argument('-o', '--output', required=True,
                    help='output rosbag2 directory (MCAP); with several bags, the folder that gets one per bag')
    ap.add_argument('-j', '--jobs', type=int, default=1,
                    help='with several bags: how many to process at once, each in its own process (default 1)')
    ap.add_argument('--params', help='ROS 2 parameters YAML (default: gait_bringup config/gait.yaml)')
    ap.add_argument('--overwrite', action='store_true', help='replace the output if it exists')
    ap.add_argument('--image-topic', default=names.TOPIC_IMAGE)
    ap.add_argument('--mask-topic', default=names.TOPIC_MASK)
    ap.add_argument('--camera-info-topic', default=names.TOPIC_CAMERA_INFO)
    ap.add_argument('--no-progress', action='store_true', help='no progress bar')
    ap.add_argument('--online', action='store_true',
                    help='fit as the live node does (each frame released at once, searches within the per-frame '
                         'budget) instead of the offline refined output')
    ap.add_argument('--prior-only', action='store_true',
                    help='hold every factor and offset at its prior (kappa, knee, shoulder, elbow and width 1, '
                         'shoulder offset 0; placement, timing and height still estimated): the untuned reference '
                         'of the same run')
    args = ap.parse_args(argv)
    if args.jobs < 1:
        print(f'process: error: --jobs must be >= 1, got {args.jobs}', file=sys.stderr)
        return 2
    if len(args.in_bag) > 1 or not _is_single_bag(args.in_bag[0]):
        return _batch(args, args.in_bag)
    in_bag = args.in_bag[0]
    try:
        summary, report = process_bag(
            in_bag, args.output, params=load_params(args.params), image_topic=args.image_topic,
            mask_topic=args.mask_topic, info_topic=args.camera_info_topic, overwrite=args.overwrite,
            progress=not args.no_progress and sys.stderr.isatty(), online=args.online,
            prior_only=args.prior_only)
    except (BagError, ConfigError) as err:
        print(f'process: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'process: interrupted; what was processed so far is in {args.output}', file=sys.stderr)
        return 130
    if summary.interrupted:
        print(f'process: interrupted; the frames read until then are in {args.output}', file=sys.stderr)
        return 130
    for line in summary.lines():
        print(line)
    n = max(summary.frames_in, 1)
    if (t := summary.stage_cpu_s) is not None:  # process_bag always measures them
        print(f'CPU per frame:    tracker {1000 * t.tracker / n:.2f} ms, keyframes {1000 * t.keyframes / n:.2f} ms, '
              f'fitter {1000 * t.fitter / n:.2f} ms')
    if summary.fitter_renders is not None:
        total, own, fitted = summary.fitter_renders
        print(f'fitter renders:   {own / max(fitted, 1):.2f} a fitted frame (correction and output mask, {fitted} '
              f'frames); key-frame searches {total - own} in all, {(total - own) / n:.2f} a frame')
    print(f'input:            {report.summary()}')
    for k, v in report.skipped_unknown_type.items():
        print(f'skipped:          {v} messages on {k} (not CDR or no schema)')
    print(f'output:           {Path(args.output)}')
    if summary.frames_in == 0:
        print('process: error: the input has no images on ' + args.image_topic, file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
