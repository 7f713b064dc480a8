"""Message-level tracker stage: images + masks in, one gait_msgs/Tracks per image out. No rclpy graph.

The live node and the offline pipeline both drive this object, so they give identical outputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gait_common.errors import ImageError
from gait_common.msgconv import image_msg_to_gray, mask_msg_to_bool, stamp_to_ns
from gait_common.streamcheck import CLOCK_JUMP, OK, StampCheck, StampCheckConfig
from gait_common.sync import StampSync, SyncConfig
from gait_msgs.msg import Tracks
from gait_tracker.tracking import FeatureTracker, TrackerConfig, TrackerOutput

STATUS_OK = 'ok'
_IDENTITY = np.eye(3).ravel().tolist()


@dataclass
class _Pending:
    index: int
    header: object
    gray: np.ndarray | None
    status: str
    detail: str


@dataclass
class TrackerCounters:
    images: int = 0
    outputs: int = 0
    resets: int = 0
    by_status: dict[str, int] = field(default_factory=dict)


class TrackerProcessor:
    """Turns sensor_msgs/Image (+ mask) messages into gait_msgs/Tracks, one per image, in arrival order."""

    def __init__(self, config: TrackerConfig | None = None, *, sync: SyncConfig | None = None,
                 stamps: StampCheckConfig | None = None) -> None:
        self.tracker = FeatureTracker(config or TrackerConfig())
        self.sync = StampSync(sync)
        self.stamps = StampCheck(stamps)
        self.counters = TrackerCounters()
        self._next_index = 0
        self.last_reset_reason = ''

    @property
    def config(self) -> TrackerConfig:
        """The tracker parameters in effect."""
        return self.tracker.config

    @property
    def pending(self) -> int:
        """Images waiting for their mask."""
        return self.sync.pending

    def reconfigure(self, config: TrackerConfig) -> None:
        """Track with ``config`` from now on.

        The tracks restart (the live tracks, the stabilising homography and the trajectory are those of
        the old parameters); images already waiting for their mask stay and are tracked with the new
        parameters once their mask comes, and the frame numbering and the stamp check carry on.
        """
        self.tracker = FeatureTracker(config)

    def on_image(self, msg, *, shed: bool = False) -> list[Tracks]:
        """Accept one image; returns the Tracks released now (possibly for earlier images).

        ``shed=True`` (the node is overloaded) reports the image with status ``shed`` without tracking it.
        """
        index = self._next_index
        self._next_index += 1
        self.counters.images += 1
        stamp = stamp_to_ns(msg.header.stamp)
        out: list[Tracks] = []
        verdict = self.stamps.check(stamp)
        if verdict == CLOCK_JUMP:
            # Everything pending belongs to the old timeline: release it first, then start afresh.
            out.extend(self._release(self.sync.flush()))
            self.sync.reset(keep_near_ns=stamp, span_ns=self.stamps.config.clock_jump_ns)
            self.tracker.reset()
            self.counters.resets += 1
            self.last_reset_reason = f'clock jumped back to {stamp} ns at frame {index}; tracker reset'
            verdict = OK
        gray, status, detail = None, STATUS_OK, ''
        if shed:
            status, detail = 'shed', 'dropped under overload: the tracker was behind by more than max_backlog_frames'
        elif verdict != OK:
            status, detail = verdict, f'stamp {stamp} ns is not after the previous image\'s {self.stamps.last_ns} ns'
        else:
            try:
                gray = image_msg_to_gray(msg)
            except ImageError as err:
                status, detail = err.reason, err.detail
        out.extend(self._release(self.sync.add_primary(stamp, _Pending(index, msg.header, gray, status, detail))))
        return out

    def on_mask(self, msg) -> list[Tracks]:
        """Accept one mask message (sensor_msgs/Image mono8)."""
        return self._release(self.sync.add_mask(stamp_to_ns(msg.header.stamp), msg))

    def flush_masks(self) -> list[Tracks]:
        """Release the images waiting for a mask that did not come (live mask timeout)."""
        return self._release(self.sync.flush())

    def flush(self) -> list[Tracks]:
        """End of stream: release every image still waiting for its mask."""
        return self.flush_masks()

    def _release(self, released) -> list[Tracks]:
        return [self._process(p, mask_msg) for _, p, mask_msg in released]

    def _process(self, p: _Pending, mask_msg) -> Tracks:
        status, detail = p.status, p.detail
        mask = None
        result: TrackerOutput | None = None
        gray = p.gray
        if status == STATUS_OK and gray is not None:  # an image with status ok was decoded
            if mask_msg is None:
                status, detail = 'no_mask', 'no mask with this stamp arrived within the sync window'
            else:
                try:
                    mask = mask_msg_to_bool(mask_msg)
                    if mask.shape != gray.shape:
                        status = 'size_mismatch'
                        detail = (f'mask is {mask.shape[1]}x{mask.shape[0]}, image is '
                                  f'{gray.shape[1]}x{gray.shape[0]}')
                        mask = None
                except ImageError as err:
                    status, detail, mask = err.reason, 'mask: ' + err.detail, None
            # Track even without a usable mask, so tracks and the trajectory survive a mask gap.
            result = self.tracker.step(gray, mask)
        return self._to_msg(p, result, status, detail, mask is not None)

    def _to_msg(self, p: _Pending, r: TrackerOutput | None, status: str, detail: str, has_mask: bool) -> Tracks:
        m = Tracks()
        m.header = p.header
        m.frame_index = p.index
        m.status = status
        m.detail = detail
        m.has_mask = has_mask
        m.homography = _IDENTITY
        if p.gray is not None:
            m.image_height, m.image_width = int(p.gray.shape[0]), int(p.gray.shape[1])
        if r is not None:
            m.ids = r.ids.astype(np.uint64).tolist()
            m.x = r.points[:, 0].astype(np.float32).tolist()
            m.y = r.points[:, 1].astype(np.float32).tolist()
            m.ages = r.ages.astype(np.uint32).tolist()
            m.is_static = r.static.astype(bool).tolist()
            m.is_head = r.head.astype(bool).tolist()
            m.homography = np.asarray(r.homography, dtype=float).ravel().tolist()
            ok = bool(np.all(np.isfinite(r.trajectory_xy)))
            m.has_trajectory = ok
            m.trajectory_x = float(r.trajectory_xy[0]) if ok else float('nan')
            m.trajectory_y = float(r.trajectory_xy[1]) if ok else float('nan')
            m.n_head = int(r.n_head)
        else:
            m.trajectory_x = m.trajectory_y = float('nan')
        self.counters.outputs += 1
        self.counters.by_status[status] = self.counters.by_status.get(status, 0) + 1
        return m
