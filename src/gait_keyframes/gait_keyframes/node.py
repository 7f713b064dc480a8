"""gait_keyframes node: /gait/tracks + /camera/mask -> /gait/cycle, /gait/key_frames, /gait/footprints."""

from __future__ import annotations

import time

from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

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
from gait_common.params import KEYFRAMES_PARAMS
from gait_common.streamcheck import StampCheckConfig
from gait_common.sync import SyncConfig
from gait_keyframes.events import EventConfig
from gait_keyframes.footprints import FootprintConfig
from gait_keyframes.processor import KeyframeOutputs, KeyframeProcessor
from gait_keyframes.support import SupportConfig
from gait_msgs.msg import Footprint, GaitCycle, KeyFrame, Tracks


def _tracks_stub(_kind: str, msg: Tracks) -> Tracks:
    """What a Tracks refused at the worker's queue cap keeps: enough for its GaitCycle (status shed)."""
    return Tracks(header=msg.header, frame_index=msg.frame_index, status=msg.status, detail=msg.detail)


class KeyframesNode(Node):
    """Thin ROS wrapper around :class:`KeyframeProcessor`; processing runs on one worker thread, in order.

    Like the tracker and the fitter, it sheds frames (status ``shed``, counted) when more than
    ``max_backlog_frames`` wait; a shed frame still gets its GaitCycle, so the fitter reports it.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('gait_keyframes', **kwargs)
        self.ev_params = ConfigParameters(self, EventConfig, prefix='events.', on_change=self._reconfigure)
        self.fp_params = ConfigParameters(self, FootprintConfig, prefix='footprints.',
                                          on_change=self._reconfigure)
        self.sp_params = ConfigParameters(self, SupportConfig, prefix='support.', on_change=self._reconfigure)
        p = declare_specs(self, KEYFRAMES_PARAMS)
        self.mask_timeout_s = p['mask_timeout_s']
        self.idle_flush_s = p['idle_flush_s']
        self._idle_flushed = False
        self.processor = KeyframeProcessor(
            self.ev_params.config, self.fp_params.config, sync=SyncConfig(window_ns=int(p['sync_window_s'] * 1e9)),
            stamps=StampCheckConfig(clock_jump_ns=int(p['clock_jump_s'] * 1e9)),
            camera_height_m=p['camera_height_m'], camera_pitch_rad=p['camera_pitch_rad'],
            support=self.sp_params.config)
        self.pub_cycle = self.create_publisher(GaitCycle, names.TOPIC_CYCLE, QOS_STREAM)
        self.pub_kf = self.create_publisher(KeyFrame, names.TOPIC_KEY_FRAMES, QOS_STREAM)
        self.pub_fp = self.create_publisher(Footprint, names.TOPIC_FOOTPRINTS, QOS_STREAM)
        self.worker = SerialWorker(self._handle, max_backlog=int(p['max_backlog_frames']), stub=_tracks_stub,
                                   name='gait_keyframes', logger=self.get_logger(),
                                   alive=self.context.ok)
        qos = input_qos(p['input_qos'])
        self.create_subscription(Tracks, names.TOPIC_TRACKS, lambda m: self.worker.submit('tracks', m, sheddable=True),
                                 QOS_STREAM)
        self.create_subscription(Image, names.TOPIC_MASK, lambda m: self.worker.submit('mask', m, droppable=True),
                                 qos, event_callbacks=qos_warning_callbacks(self, names.TOPIC_MASK))
        self.create_subscription(CameraInfo, names.TOPIC_CAMERA_INFO,
                                 lambda m: self.worker.submit('info', m, droppable=True), qos)
        self._last_input = time.monotonic()
        self.create_timer(0.1, lambda: self.worker.submit('tick', None, coalesce=True))
        self.diag = Diagnostics(self, 'gait_keyframes', self._diag_values)
        self._resets = 0

    def _reconfigure(self, _config) -> None:
        self.worker.submit('config', None)

    def _handle(self, kind: str, msg, shed: bool) -> None:
        p = self.processor
        if kind == 'tracks':
            t0 = time.perf_counter()
            self._last_input = time.monotonic()
            self._idle_flushed = False
            self._publish(p.on_tracks(msg, shed=shed))
            self.diag.timed(t0)
        elif kind == 'mask':
            self._last_input = time.monotonic()
            self._publish(p.on_mask(msg))
        elif kind == 'info':
            p.on_camera_info(msg)
        elif kind == 'tick':
            self._flush_stale()
        elif kind == 'config':
            p.event_config, p.footprint_config = self.ev_params.config, self.fp_params.config
            p.events = type(p.events)(p.event_config)
            p.support = type(p.support)(self.sp_params.config)
            p.reset()
            self.get_logger().info('key-frame parameters changed; event detection restarted')

    def _publish(self, out: KeyframeOutputs) -> None:
        # Events first, so a GaitCycle never names an event its subscribers have not been sent.
        for m in out.key_frames:
            self.pub_kf.publish(m)
        for m in out.footprints:
            self.pub_fp.publish(m)
        for m in out.cycles:
            self.pub_cycle.publish(m)
        if self.processor.counters.resets != self._resets:
            self._resets = self.processor.counters.resets
            self.get_logger().warning(self.processor.last_reset_reason)
            self.diag.warn(self.processor.last_reset_reason)

    def _flush_stale(self) -> None:
        idle = time.monotonic() - self._last_input
        if idle > self.idle_flush_s and not self._idle_flushed:
            # The stream has ended (or paused): decide the events the confirmation lag still holds.
            self._idle_flushed = True
            self._publish(self.processor.flush())
        elif self.processor.sync.pending and idle > self.mask_timeout_s:
            self._publish(self.processor.flush_masks())

    def _diag_values(self):
        c = self.processor.counters
        d = {'frames': c.frames, 'key_frames': c.key_frames, 'peaks': c.peaks, 'footprints': c.footprints,
             'resets': c.resets, **self.worker.diagnostics()}
        if self.processor.camera_error:
            d['camera'] = self.processor.camera_error
        return d

    def destroy_node(self) -> None:
        self.worker.stop()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(KeyframesNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
