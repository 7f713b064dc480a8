"""gait_fitter node: /gait/cycle + /camera/mask -> /gait/joint_states, /gait/model_mask, /gait/status."""

from __future__ import annotations

import time

from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from gait_common import names
from gait_common.msgconv import stamp_to_ns
from gait_common.node_util import (
    QOS_LATCHED,
    QOS_STREAM,
    ConfigParameters,
    Diagnostics,
    SerialWorker,
    declare_specs,
    input_qos,
    qos_warning_callbacks,
    run_node,
)
from gait_common.params import FITTER_PARAMS
from gait_common.streamcheck import StampCheckConfig
from gait_common.sync import SyncConfig
from gait_fitter.fitting import FitterConfig
from gait_fitter.processor import FitterOutputs, FitterProcessor
from gait_msgs.msg import FrameStatus, GaitCycle


class FitterNode(Node):
    """Thin ROS wrapper around :class:`FitterProcessor`; processing runs on one worker thread, in order."""

    def __init__(self, **kwargs) -> None:
        super().__init__('gait_fitter', **kwargs)
        self.params = ConfigParameters(self, FitterConfig, on_change=self._reconfigure)
        p = declare_specs(self, FITTER_PARAMS)
        self.mask_timeout_s = p['mask_timeout_s']
        self.idle_flush_s = p['idle_flush_s']
        self.processor = FitterProcessor(
            self.params.config, sync=SyncConfig(window_ns=int(p['sync_window_s'] * 1e9)),
            stamps=StampCheckConfig(clock_jump_ns=int(p['clock_jump_s'] * 1e9)),
            camera_height_m=p['camera_height_m'], camera_pitch_rad=p['camera_pitch_rad'],
            publish_model_mask=p['publish_model_mask'], publish_markers=p['publish_markers'])
        self.pub_js = self.create_publisher(JointState, names.TOPIC_JOINT_STATES, QOS_STREAM)
        self.pub_mask = self.create_publisher(Image, names.TOPIC_MODEL_MASK, QOS_STREAM)
        self.pub_status = self.create_publisher(FrameStatus, names.TOPIC_STATUS, QOS_STREAM)
        self.pub_markers = self.create_publisher(MarkerArray, names.TOPIC_MARKERS, QOS_STREAM)
        # The URDF of the fitted body, latched for late joiners (robot_state_publisher, RViz, Foxglove).
        self.pub_urdf = self.create_publisher(String, names.TOPIC_ROBOT_DESCRIPTION, QOS_LATCHED)
        self.pub_urdf.publish(String(data=self.processor.robot_description()))
        # A GaitCycle is small (a header and the recent key frames, which time the frames after it): refused
        # at the queue cap it is kept whole and handled as shed.
        self.worker = SerialWorker(self._handle, max_backlog=int(p['max_backlog_frames']), stub=lambda _k, m: m,
                                   name='gait_fitter', logger=self.get_logger(),
                                   alive=self.context.ok)
        self.create_subscription(GaitCycle, names.TOPIC_CYCLE, lambda m: self.worker.submit('cycle', m, sheddable=True),
                                 QOS_STREAM)
        self.create_subscription(Image, names.TOPIC_MASK, self._on_mask, input_qos(p['input_qos']),
                                 event_callbacks=qos_warning_callbacks(self, names.TOPIC_MASK))
        self.create_subscription(CameraInfo, names.TOPIC_CAMERA_INFO,
                                 lambda m: self.worker.submit('info', m, droppable=True), input_qos(p['input_qos']))
        self._last_input = time.monotonic()
        self.create_timer(0.1, lambda: self.worker.submit('tick', None, coalesce=True))
        self.diag = Diagnostics(self, 'gait_fitter', self._diag_values)
        self._resets = 0
        self._idle_flushed = False

    def _on_mask(self, msg) -> None:
        if not self.worker.submit('mask', msg, droppable=True):  # refused at the queue cap: say so in its status
            self.processor.note_dropped_mask(stamp_to_ns(msg.header.stamp))

    def _reconfigure(self, config: FitterConfig) -> None:
        self.worker.submit('config', config)

    def _handle(self, kind: str, msg, shed: bool) -> None:
        p = self.processor
        if kind == 'cycle':
            t0 = time.perf_counter()
            self._last_input = time.monotonic()
            self._idle_flushed = False
            self._publish(p.on_cycle(msg, shed=shed))
            self.diag.timed(t0)
        elif kind == 'mask':
            self._last_input = time.monotonic()
            self._publish(p.on_mask(msg))
        elif kind == 'info':
            p.on_camera_info(msg)
        elif kind == 'tick':
            idle = time.monotonic() - self._last_input
            if idle > self.idle_flush_s and not self._idle_flushed:
                self._idle_flushed = True
                self._publish(p.flush())
            elif p.sync.pending and idle > self.mask_timeout_s:
                self._publish(p.flush_masks())
        elif kind == 'config':
            p.config = msg
            p.fitter = type(p.fitter)(msg)
            p._camera_key = None
            self.get_logger().info('fitter parameters changed; fitting restarted')

    def _publish(self, out: FitterOutputs) -> None:
        # Frame by frame (JointState, model mask, status), paced when a held batch is released at once:
        # a burst of many large model masks made the transport drop the JointStates sent with it.
        masks = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in out.model_masks}
        joints = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in out.joint_states}
        burst = len(out.statuses) > 1
        for st in out.statuses:
            key = (st.header.stamp.sec, st.header.stamp.nanosec)
            if key in joints:
                self.pub_js.publish(joints.pop(key))
            if key in masks:
                self.pub_mask.publish(masks.pop(key))
            self.pub_status.publish(st)
            if burst:
                time.sleep(0.002)
        for m in joints.values():
            self.pub_js.publish(m)
        for m in masks.values():
            self.pub_mask.publish(m)
        for m in out.markers:
            self.pub_markers.publish(m)
        if out.robot_description is not None:
            self.pub_urdf.publish(String(data=out.robot_description))
        if self.processor.counters.resets != self._resets:
            self._resets = self.processor.counters.resets
            self.get_logger().warning(self.processor.last_reset_reason)
            self.diag.warn(self.processor.last_reset_reason)

    def destroy_node(self) -> None:
        self.worker.stop()
        super().destroy_node()

    def _diag_values(self):
        c = self.processor.counters
        d = {'frames': c.frames, 'fitted': c.fitted, 'resets': c.resets, **self.worker.diagnostics(),
             'mean_rqi': f'{c.rqi_sum / c.fitted:.3f}' if c.fitted else 'n/a',
             **{f'reason.{k}': v for k, v in c.by_reason.items()}}
        if self.processor.camera_error:
            d['camera'] = self.processor.camera_error
        return d


def main(args=None) -> int:
    return run_node(FitterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
