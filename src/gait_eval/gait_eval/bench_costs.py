"""Cost per call of the fitter's building blocks: `python -m gait_eval.bench_costs [--repeat N]`.

Reports wall-clock and CPU milliseconds per call of a full-frame silhouette render, a render inside the
model's bounding box, and one `BodyMarkers.make` (the RViz meshes), at 320x240 and 854x480. Figures only:
this machine is shared, so nothing here is a pass/fail threshold.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

import numpy as np

from gait_common.camera import CameraModel
from gait_fitter.body import BodyShape
from gait_fitter.kinematics import place_on_foot
from gait_fitter.motion import MotionModel
from gait_fitter.render import SilhouetteRenderer


def per_call_ms(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """(wall, CPU) milliseconds per call of ``fn`` over ``repeat`` calls, after one warm-up call."""
    fn()
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(repeat):
        fn()
    return ((time.perf_counter() - w0) / repeat * 1e3, (time.process_time() - c0) / repeat * 1e3)


def walking_pose(body: BodyShape, phase: float, depth_m: float = 5.0) -> np.ndarray:
    """A 16-vector pose of the normative walk at ``phase``, its foot on the floor at depth ``depth_m``."""
    angles = MotionModel.default().angles(phase)
    xyz = place_on_foot(angles, body, stance_side='r', foot_xy=(0.0, depth_m), yaw=0.0)
    return np.r_[xyz, 0.0, angles]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='bench_costs', description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=int, default=200, help='calls per figure')
    args = ap.parse_args(argv)
    from builtin_interfaces.msg import Time

    from gait_fitter.markers import BodyMarkers

    body = BodyShape.from_height(1.75)
    print('| what | image | wall ms/call | CPU ms/call |')
    print('|---|---|---|---|')
    for w, h in ((320, 240), (854, 480)):
        ren = SilhouetteRenderer(body, CameraModel.default(w, h))
        pose = walking_pose(body, 0.2)
        roi = ren.bbox(pose, margin_px=2)
        for what, fn in (('render, full frame', lambda r=ren, p=pose: r.render(p)),
                         (f'render, bounding box {roi[2]}x{roi[3]}', lambda r=ren, p=pose, b=roi: r.render(p, roi=b))):
            wall, cpu = per_call_ms(fn, args.repeat)
            print(f'| {what} | {w}x{h} | {wall:.3f} | {cpu:.3f} |')
    bm = BodyMarkers(body)
    pose = walking_pose(body, 0.2)
    wall, cpu = per_call_ms(lambda: bm.make(pose, Time()), max(1, args.repeat // 10))
    print(f'| BodyMarkers.make ({16 * bm.triangles_per_part} triangles) | - | {wall:.3f} | {cpu:.3f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
