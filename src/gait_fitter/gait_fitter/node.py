"""gait_fitter node: gait/cycle + camera/mask -> gait/joint_states, gait/model_mask, gait/status."""

from __future__ import annotations

from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from gait_common import names
from gait_common.msgconv import stamp_to_ns
from gait_common.node_util import QOS_LATCHED, QOS_STREAM, ConfigParameters, PacedPublisher, StageNode, run_node
from gait_common.params import FITTER_PARAMS
from gait_fitter.config import FitterConfig
from gait_fitter.processor import FitterOutputs, FitterProcessor
from gait_msgs.msg import FrameStatus, GaitCycle


class FitterNode(StageNode[FitterProcessor]):
    """Thin ROS wrapper around :class:`FitterProcessor` (the skeleton: :class:`StageNode`).

    A GaitCycle is small (a header and the recent key frames, which time the frames after it): refused at the
    queue cap it is kept whole and handled as shed (the default :meth:`StageNode.stub`).
    """

    RECONFIGURED = 'fitter parameters changed; fitting restarted'
    KEY_PARAMETERS = ('input_qos', 'sync_window_s', 'mask_timeout_s', 'idle_flush_s', 'clock_jump_s',
                      'max_backlog_frames', 'camera_height_m', 'camera_pitch_rad', 'publish_model_mask',
                      'publish_markers', 'mode', 'release', 'search_budget', 'tune_factors')

    def __init__(self, **kwargs) -> None:
        super().__init__('gait_fitter', FITTER_PARAMS, **kwargs)
        self.params = ConfigParameters(self, FitterConfig, on_change=self.request_reconfigure)
        p = self.stage_params
        self.processor = FitterProcessor(
            self.params.config, sync=self.sync_config, stamps=self.stamp_config,
            camera_height_m=p['camera_height_m'], camera_pitch_rad=p['camera_pitch_rad'],
            publish_model_mask=p['publish_model_mask'], publish_markers=p['publish_markers'])
        self.pub_js = self.create_publisher(JointState, names.TOPIC_JOINT_STATES, QOS_STREAM)
        self.pub_mask = self.create_publisher(Image, names.TOPIC_MODEL_MASK, QOS_STREAM)
        self.pub_status = self.create_publisher(FrameStatus, names.TOPIC_STATUS, QOS_STREAM)
        self.pub_markers = self.create_publisher(MarkerArray, names.TOPIC_MARKERS, QOS_STREAM)
        # The URDF of the fitted body, latched for late joiners (robot_state_publisher, RViz, Foxglove).
        self.pub_urdf = self.create_publisher(String, names.TOPIC_ROBOT_DESCRIPTION, QOS_LATCHED)
        self.pub_urdf.publish(String(data=self.processor.robot_description()))
        self.output = PacedPublisher(min_interval_s=0.002, name='gait_fitter_publisher', logger=self.get_logger(),
                                     alive=self.context.ok)
        # The frames a key frame releases go to the publisher one by one as they are fitted.
        self.processor.stream_to(self.publish_outputs)
        self.subscribe(GaitCycle, names.TOPIC_CYCLE, 'cycle', self.processor.on_cycle, frames=True, qos=QOS_STREAM)
        # A mask refused at the queue cap: its frame's status then says shed (and why), not no_mask.
        self.subscribe(Image, names.TOPIC_MASK, 'mask', self.processor.on_mask,
                       on_refused=lambda m: self.processor.note_dropped_mask(stamp_to_ns(m.header.stamp)))
        self.subscribe(CameraInfo, names.TOPIC_CAMERA_INFO, 'info', self.processor.on_camera_info, activity=False)
        self.start()

    def apply_config(self, config: FitterConfig) -> FitterOutputs:
        return self.processor.reconfigure(config)

    def publish_outputs(self, out: FitterOutputs) -> None:
        # Frame by frame (JointState, model mask, status), on the publisher's thread: frames released together
        # go out paced (a burst of many large model masks made the transport drop the JointStates sent with it)
        # while the worker goes on.
        masks = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in out.model_masks}
        joints = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in out.joint_states}
        for st in out.statuses:
            key = (st.header.stamp.sec, st.header.stamp.nanosec)
            frame = [(self.pub_js, joints.pop(key))] if key in joints else []
            frame += [(self.pub_mask, masks.pop(key))] if key in masks else []
            self.output.put([*frame, (self.pub_status, st)])
        rest = [(self.pub_js, m) for m in joints.values()] + [(self.pub_mask, m) for m in masks.values()]
        rest += [(self.pub_markers, m) for m in out.markers]
        if out.robot_description is not None:
            rest.append((self.pub_urdf, String(data=out.robot_description)))
        self.output.put(rest, frame=False)

    def destroy_node(self) -> None:
        worker = getattr(self, 'worker', None)
        if worker is not None:
            worker.stop()  # its last outputs are queued before the publisher drains
        self.output.stop()
        super().destroy_node()

    def stage_diagnostics(self) -> dict:
        c = self.processor.counters
        return {'frames': c.frames, 'fitted': c.fitted,
                'mean_rqi': f'{c.rqi_sum / c.fitted:.3f}' if c.fitted else 'n/a',
                **{f'reason.{k}': v for k, v in c.by_reason.items()}, **self.output.diagnostics()}


def main(args=None) -> int:
    return run_node(FitterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
