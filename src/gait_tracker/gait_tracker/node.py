"""gait_tracker node: camera/image_raw + camera/mask -> gait/tracks (one per image)."""

from __future__ import annotations

from sensor_msgs.msg import Image

from gait_common import names
from gait_common.node_util import QOS_STREAM, ConfigParameters, StageNode, run_node
from gait_common.params import TRACKER_PARAMS
from gait_msgs.msg import Tracks
from gait_tracker.processor import TrackerProcessor
from gait_tracker.tracking import TrackerConfig


class TrackerNode(StageNode[TrackerProcessor]):
    """Thin ROS wrapper around :class:`TrackerProcessor` (the skeleton: :class:`StageNode`)."""

    RECONFIGURED = 'tracker parameters changed; tracks restarted'
    KEY_PARAMETERS = ('input_qos', 'sync_window_s', 'mask_timeout_s', 'clock_jump_s', 'max_backlog_frames',
                      'window_px', 'tiles', 'max_corners_per_tile', 'stabilize')

    def __init__(self, **kwargs) -> None:
        super().__init__('gait_tracker', TRACKER_PARAMS, **kwargs)
        self.params = ConfigParameters(self, TrackerConfig, on_change=self.request_reconfigure)
        self.processor = TrackerProcessor(self.params.config, sync=self.sync_config, stamps=self.stamp_config)
        self.pub = self.create_publisher(Tracks, names.TOPIC_TRACKS, QOS_STREAM)
        self.subscribe(Image, names.TOPIC_IMAGE, 'image', self.processor.on_image, frames=True)
        self.subscribe(Image, names.TOPIC_MASK, 'mask', self.processor.on_mask)
        self.start()

    def stub(self, _kind: str, msg: Image) -> Image:
        """An image refused at the queue cap keeps its header, for its Tracks (status shed)."""
        return Image(header=msg.header)

    def apply_config(self, config: TrackerConfig) -> None:
        self.processor.reconfigure(config)

    def publish_outputs(self, out: list[Tracks]) -> None:
        for m in out:
            self.pub.publish(m)

    def stage_diagnostics(self) -> dict:
        c = self.processor.counters
        return {'images': c.images, 'tracks_out': c.outputs, 'pending_mask': self.processor.pending,
                **{f'status.{k}': v for k, v in c.by_status.items()}}


def main(args=None) -> int:
    return run_node(TrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
