"""gait_tracker node: /camera/image_raw + /camera/mask -> /gait/tracks (one per image)."""

from __future__ import annotations

import time

from rclpy.node import Node
from sensor_msgs.msg import Image

from gait_common import names
from gait_common.node_util import (
    QOS_STREAM,
    ConfigParameters,
    Diagnostics,
    declare_specs,
    input_qos,
    qos_warning_callbacks,
    run_node,
)
from gait_common.params import TRACKER_PARAMS
from gait_common.streamcheck import StampCheckConfig
from gait_common.sync import SyncConfig
from gait_msgs.msg import Tracks
from gait_tracker.processor import TrackerProcessor
from gait_tracker.tracking import TrackerConfig


class TrackerNode(Node):
    """Thin ROS wrapper around :class:`TrackerProcessor`."""

    def __init__(self, **kwargs) -> None:
        super().__init__('gait_tracker', **kwargs)
        self.params = ConfigParameters(self, TrackerConfig, on_change=self._reconfigure)
        p = declare_specs(self, TRACKER_PARAMS)
        self.mask_timeout_s = p['mask_timeout_s']
        self.processor = TrackerProcessor(
            self.params.config, sync=SyncConfig(window_ns=int(p['sync_window_s'] * 1e9)),
            stamps=StampCheckConfig(clock_jump_ns=int(p['clock_jump_s'] * 1e9)))
        self.pub = self.create_publisher(Tracks, names.TOPIC_TRACKS, QOS_STREAM)
        qos = input_qos(p['input_qos'])
        self.create_subscription(Image, names.TOPIC_IMAGE, self.on_image, qos,
                                 event_callbacks=qos_warning_callbacks(self, names.TOPIC_IMAGE))
        self.create_subscription(Image, names.TOPIC_MASK, self.on_mask, qos,
                                 event_callbacks=qos_warning_callbacks(self, names.TOPIC_MASK))
        self._last_input = time.monotonic()
        self.create_timer(0.1, self._flush_stale)
        self.diag = Diagnostics(self, 'gait_tracker', self._diag_values)
        self._resets_logged = 0

    def _reconfigure(self, config: TrackerConfig) -> None:
        self.processor.tracker = type(self.processor.tracker)(config)
        self.get_logger().info('tracker parameters changed; tracks restarted')

    def _publish(self, out: list[Tracks]) -> None:
        for m in out:
            self.pub.publish(m)
        if self.processor.counters.resets != self._resets_logged:
            self._resets_logged = self.processor.counters.resets
            self.get_logger().warning(self.processor.last_reset_reason)
            self.diag.warn(self.processor.last_reset_reason)

    def on_image(self, msg: Image) -> None:
        t0 = time.perf_counter()
        self._last_input = time.monotonic()
        self._publish(self.processor.on_image(msg))
        self.diag.timed(t0)

    def on_mask(self, msg: Image) -> None:
        self._last_input = time.monotonic()
        self._publish(self.processor.on_mask(msg))

    def _flush_stale(self) -> None:
        if self.processor.sync.pending and time.monotonic() - self._last_input > self.mask_timeout_s:
            self._publish(self.processor.flush())

    def _diag_values(self):
        c = self.processor.counters
        return {'images': c.images, 'tracks_out': c.outputs, 'resets': c.resets,
                'pending': self.processor.sync.pending, **{f'status.{k}': v for k, v in c.by_status.items()}}


def main(args=None) -> int:
    return run_node(TrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
