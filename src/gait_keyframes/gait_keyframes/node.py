"""gait_keyframes node: gait/tracks + camera/mask -> gait/cycle, gait/key_frames, gait/footprints."""

from __future__ import annotations

from sensor_msgs.msg import CameraInfo, Image

from gait_common import names
from gait_common.node_util import QOS_STREAM, ConfigParameters, StageNode, run_node
from gait_common.params import KEYFRAMES_PARAMS
from gait_keyframes.events import EventConfig
from gait_keyframes.footprints import FootprintConfig
from gait_keyframes.processor import KeyframeOutputs, KeyframeProcessor
from gait_keyframes.support import SupportConfig
from gait_msgs.msg import Footprint, GaitCycle, KeyFrame, Tracks


class KeyframesNode(StageNode[KeyframeProcessor]):
    """Thin ROS wrapper around :class:`KeyframeProcessor` (the skeleton: :class:`StageNode`).

    A frame shed here still gets its GaitCycle (status ``shed``), so the fitter reports it.
    """

    RECONFIGURED = 'key-frame parameters changed; event detection restarted'
    KEY_PARAMETERS = ('input_qos', 'sync_window_s', 'mask_timeout_s', 'idle_flush_s', 'clock_jump_s',
                      'max_backlog_frames', 'camera_height_m', 'camera_pitch_rad', 'events.smooth_window_frames',
                      'events.min_prominence_px', 'support.window_frames')

    def __init__(self, **kwargs) -> None:
        super().__init__('gait_keyframes', KEYFRAMES_PARAMS, **kwargs)
        self.ev_params = ConfigParameters(self, EventConfig, prefix='events.', on_change=self.request_reconfigure)
        self.fp_params = ConfigParameters(self, FootprintConfig, prefix='footprints.',
                                          on_change=self.request_reconfigure)
        self.sp_params = ConfigParameters(self, SupportConfig, prefix='support.', on_change=self.request_reconfigure)
        p = self.stage_params
        self.processor = KeyframeProcessor(
            self.ev_params.config, self.fp_params.config, sync=self.sync_config, stamps=self.stamp_config,
            camera_height_m=p['camera_height_m'], camera_pitch_rad=p['camera_pitch_rad'],
            support=self.sp_params.config)
        self.pub_cycle = self.create_publisher(GaitCycle, names.TOPIC_CYCLE, QOS_STREAM)
        self.pub_kf = self.create_publisher(KeyFrame, names.TOPIC_KEY_FRAMES, QOS_STREAM)
        self.pub_fp = self.create_publisher(Footprint, names.TOPIC_FOOTPRINTS, QOS_STREAM)
        self.subscribe(Tracks, names.TOPIC_TRACKS, 'tracks', self.processor.on_tracks, frames=True, qos=QOS_STREAM)
        self.subscribe(Image, names.TOPIC_MASK, 'mask', self.processor.on_mask)
        self.subscribe(CameraInfo, names.TOPIC_CAMERA_INFO, 'info', self.processor.on_camera_info, activity=False)
        self.start()

    def stub(self, _kind: str, msg: Tracks) -> Tracks:
        """A Tracks refused at the queue cap keeps enough for its GaitCycle (status shed)."""
        return Tracks(header=msg.header, frame_index=msg.frame_index, status=msg.status, detail=msg.detail)

    def apply_config(self, _config) -> None:
        # Any of the three groups changed: hand over all three as they are now.
        self.processor.reconfigure(self.ev_params.config, self.fp_params.config, self.sp_params.config)

    def publish_outputs(self, out: KeyframeOutputs) -> None:
        # Events first, so a GaitCycle never names an event its subscribers have not been sent.
        for m in out.key_frames:
            self.pub_kf.publish(m)
        for m in out.footprints:
            self.pub_fp.publish(m)
        for m in out.cycles:
            self.pub_cycle.publish(m)

    def stage_diagnostics(self) -> dict:
        c = self.processor.counters
        return {'frames': c.frames, 'key_frames': c.key_frames, 'peaks': c.peaks, 'footprints': c.footprints}


def main(args=None) -> int:
    return run_node(KeyframesNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
