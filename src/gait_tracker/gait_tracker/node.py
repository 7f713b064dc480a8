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
    SerialWorker,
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
from gait_tracker.tracking import FeatureTracker, TrackerConfig


def _image_stub(_kind: str, msg: Image) -> Image:
    """What an image refused at the worker's queue cap keeps: its header, for its Tracks (status shed)."""
    return Image(header=msg.header)


class TrackerNode(Node):
    """Thin ROS wrapper around :class:`TrackerProcessor`; processing runs on one worker thread, in order."""

    def __init__(self, **kwargs) -> None:
        super().__init__('gait_tracker', **kwargs)
        self.params = ConfigParameters(self, TrackerConfig, on_change=self._reconfigure)
        p = declare_specs(self, TRACKER_PARAMS)
        self.mask_timeout_s = p['mask_timeout_s']
        self.processor = TrackerProcessor(
            self.params.config, sync=SyncConfig(window_ns=int(p['sync_window_s'] * 1e9)),
            stamps=StampCheckConfig(clock_jump_ns=int(p['clock_jump_s'] * 1e9)))
        self.pub = self.create_publisher(Tracks, names.TOPIC_TRACKS, QOS_STREAM)
        self.worker = SerialWorker(self._handle, max_backlog=int(p['max_backlog_frames']), stub=_image_stub,
                                   name='gait_tracker', logger=self.get_logger(),
                                   alive=self.context.ok)
        qos = input_qos(p['input_qos'])
        self.create_subscription(Image, names.TOPIC_IMAGE, lambda m: self.worker.submit('image', m, sheddable=True),
                                 qos, event_callbacks=qos_warning_callbacks(self, names.TOPIC_IMAGE))
        self.create_subscription(Image, names.TOPIC_MASK, lambda m: self.worker.submit('mask', m, droppable=True), qos,
                                 event_callbacks=qos_warning_callbacks(self, names.TOPIC_MASK))
        self._last_input = time.monotonic()
        self.create_timer(0.1, lambda: self.worker.submit('tick', None, coalesce=True))
        self.diag = Diagnostics(self, 'gait_tracker', self._diag_values)
        self._resets_logged = 0

    def _reconfigure(self, config: TrackerConfig) -> None:
        self.worker.submit('config', config)

    def _handle(self, kind: str, msg, shed: bool) -> None:
        p = self.processor
        if kind == 'image':
            t0 = time.perf_counter()
            self._last_input = time.monotonic()
            self._publish(p.on_image(msg, shed=shed))
            self.diag.timed(t0)
        elif kind == 'mask':
            self._last_input = time.monotonic()
            self._publish(p.on_mask(msg))
        elif kind == 'tick':
            if p.sync.pending and time.monotonic() - self._last_input > self.mask_timeout_s:
                self._publish(p.flush())
        elif kind == 'config':
            p.tracker = FeatureTracker(msg)
            self.get_logger().info('tracker parameters changed; tracks restarted')

    def _publish(self, out: list[Tracks]) -> None:
        for m in out:
            self.pub.publish(m)
        if self.processor.counters.resets != self._resets_logged:
            self._resets_logged = self.processor.counters.resets
            self.get_logger().warning(self.processor.last_reset_reason)
            self.diag.warn(self.processor.last_reset_reason)

    def _diag_values(self):
        c = self.processor.counters
        d = {'images': c.images, 'tracks_out': c.outputs, 'resets': c.resets,
             'pending_mask': self.processor.sync.pending, **self.worker.diagnostics(),
             **{f'status.{k}': v for k, v in c.by_status.items()}}
        return d

    def destroy_node(self) -> None:
        self.worker.stop()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(TrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
