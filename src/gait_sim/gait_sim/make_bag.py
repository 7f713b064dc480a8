"""`make bag` / `ros2 run gait_sim make_bag -o bags/default`: render the project's own synthetic walk.

The walker is the project's body model (16 superquadrics) driven by its normative motion model, with
the stance foot planted (gait_sim.synthesis). The bag holds the inputs (image, mask, camera_info)
and the ground truth on topics of their own: joint angles, key frames (double support) and
footprints. Deterministic for a given seed.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np

from gait_common import names
from gait_common.camera import CameraModel

#: First stamp of generated bags (s since the epoch): fixed, so the bag is reproducible.
START_S = 1_765_000_000


@dataclass(frozen=True)
class BagSpec:
    """What to render. Defaults make the bundled bag (a few MiB)."""

    width: int = 320
    height: int = 240
    fps: float = 25.0
    n_frames: int = 80
    height_m: float = 1.75
    cadence_steps_per_min: float = 110.0
    kappa: float = 1.1
    knee_scale: float = 1.0
    shoulder_scale: float = 1.2
    elbow_scale: float = 1.0
    direction: int = 1
    depth_y_m: float = 7.0
    camera_height_m: float = 1.0
    seed: int = 7
    encoding: str = 'bgr8'


def write_bag(path, spec: BagSpec = BagSpec(), *, overwrite: bool = False) -> dict[str, int]:
    """Render ``spec`` and write the bag; returns message counts per topic."""
    from gait_sim.synthesis import synthesize_walk

    cam = CameraModel.default(spec.width, spec.height, height_m=spec.camera_height_m)
    walk = synthesize_walk(n_frames=spec.n_frames, fps=spec.fps, height_m=spec.height_m,
                           cadence_steps_per_min=spec.cadence_steps_per_min, kappa=spec.kappa,
                           knee_scale=spec.knee_scale, shoulder_scale=spec.shoulder_scale,
                           elbow_scale=spec.elbow_scale, direction=spec.direction, depth_y_m=spec.depth_y_m)
    return write_walk(path, walk, cam, fps=spec.fps, seed=spec.seed, encoding=spec.encoding, overwrite=overwrite)


def write_walk(path, walk, cam: CameraModel, *, fps: float, seed: int, encoding: str = 'bgr8',
               overwrite: bool = False) -> dict[str, int]:
    """Render a SyntheticWalk with ``cam``; write the inputs and the ground truth. Returns counts per topic."""
    from geometry_msgs.msg import Point
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import Header

    from gait_bringup.bagio import BagWriter
    from gait_common.msgconv import camera_info_msg, fill_image_msg, set_stamp
    from gait_msgs.msg import Footprint, KeyFrame
    from gait_sim.synthesis import render_frames

    n_frames = len(walk.poses)
    period_ns = round(1e9 / fps)
    stamps = [START_S * 1_000_000_000 + i * period_ns for i in range(n_frames)]

    def header(i: int) -> Header:
        h = Header()
        set_stamp(h.stamp, stamps[i])
        h.frame_id = 'camera'
        return h

    with BagWriter(path, overwrite=overwrite) as w:
        for i, (bgr, mask) in enumerate(render_frames(walk, cam, rng_seed=seed)):
            t = stamps[i]
            w.write_ros(names.TOPIC_CAMERA_INFO, camera_info_msg(cam, header(i)), t)
            img = Image()
            img.header = header(i)
            fill_image_msg(img, bgr[..., ::-1] if encoding == 'rgb8' else bgr, encoding=encoding)
            w.write_ros(names.TOPIC_IMAGE, img, t)
            m = Image()
            m.header = header(i)
            fill_image_msg(m, mask.astype(np.uint8) * 255)
            w.write_ros(names.TOPIC_MASK, m, t)
            js = JointState()
            js.header = header(i)
            js.header.frame_id = names.GROUND_FRAME
            js.name = list(names.JOINT_NAMES)
            js.position = [float(v) for v in walk.poses[i]]
            w.write_ros(names.TOPIC_GT_JOINT_STATES, js, t)
        prev = None
        for k in walk.key_frame_indices:
            k = int(k)
            kf = KeyFrame()
            kf.header = header(k)
            kf.frame_index = k
            kf.confirmed_frame_index = k
            kf.trajectory_y = math.nan
            kf.half_period_s = (stamps[k] - stamps[prev]) * 1e-9 if prev is not None else math.nan
            prev = k
            w.write_ros(names.TOPIC_GT_KEY_FRAMES, kf, stamps[k])
        for fp in walk.footprints:
            if fp.first_frame < 0:
                continue
            mid = (fp.first_frame + fp.last_frame) // 2
            f = Footprint()
            f.header = header(mid)
            f.peak_frame_index = mid
            uv, _ = cam.project(np.array([fp.xy[0], fp.xy[1], 0.0]))
            f.image_point = Point(x=float(uv[0]), y=float(uv[1]), z=0.0)
            f.stabilised_point = f.image_point
            f.first_frame_index, f.last_frame_index = int(fp.first_frame), int(fp.last_frame)
            f.n_points = 0
            f.has_floor_position = True
            f.floor_position = Point(x=float(fp.xy[0]), y=float(fp.xy[1]), z=0.0)
            f.step_length_px = f.step_length_m = f.stride_length_m = math.nan
            w.write_ros(names.TOPIC_GT_FOOTPRINTS, f, stamps[mid])
        return dict(w.counts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='make_bag', description=__doc__)
    ap.add_argument('-o', '--output', required=True, help='output rosbag2 directory')
    ap.add_argument('--frames', type=int, default=BagSpec.n_frames)
    ap.add_argument('--width', type=int, default=BagSpec.width)
    ap.add_argument('--height', type=int, default=BagSpec.height)
    ap.add_argument('--fps', type=float, default=BagSpec.fps)
    ap.add_argument('--cadence', type=float, default=BagSpec.cadence_steps_per_min, help='steps per minute')
    ap.add_argument('--direction', type=int, choices=(1, -1), default=1, help='+1 walks right, -1 left')
    ap.add_argument('--encoding', choices=('bgr8', 'rgb8'), default='bgr8')
    ap.add_argument('--seed', type=int, default=BagSpec.seed)
    ap.add_argument('--overwrite', action='store_true')
    args = ap.parse_args(argv)
    spec = BagSpec(width=args.width, height=args.height, fps=args.fps, n_frames=args.frames,
                   cadence_steps_per_min=args.cadence, direction=args.direction, seed=args.seed,
                   encoding=args.encoding)
    counts = write_bag(args.output, spec, overwrite=args.overwrite)
    for topic, n in sorted(counts.items()):
        print(f'{topic}: {n}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
