"""gait_segmenter node: camera/image_raw -> camera/mask (mono8 0/255, the image's header) by background subtraction.

With ``background_video`` (the empty scene) the background is learned from it and frozen; without, it is a
rolling estimate: the median of a ring buffer of ``rolling_frames`` frames, one taken every ``rolling_period``
frames (:class:`gait_tracker.segmentation.RollingBackground`), so a person in view when the node starts leaves
no lasting ghost. Either way each frame's exposure and white balance are matched to the background.
"""

from __future__ import annotations

import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import Image

from gait_common import names
from gait_common.errors import ConfigError, ImageError
from gait_common.msgconv import fill_image_msg, image_msg_to_array
from gait_common.node_util import (
    QOS_INPUT_RELIABLE,
    ConfigParameters,
    Diagnostics,
    declare_specs,
    input_qos,
    qos_warning_callbacks,
    run_node,
    start_up,
)
from gait_common.params import INPUT_QOS, ParamSpec
from gait_tracker.segmentation import Segmenter, SegmenterConfig, read_video


def mask_msg(header, mask) -> Image:
    """A mono8 (0/255) sensor_msgs/Image of a (H, W) bool mask, with ``header`` (the image's)."""
    m = Image()
    m.header = header
    fill_image_msg(m, mask.astype('uint8') * 255)
    return m


def _check_path(value) -> None:
    if not isinstance(value, str):
        raise ConfigError(f'background_video must be a path string, got {value!r}')


#: Video of the empty scene (read once at start-up).
BACKGROUND_VIDEO = ParamSpec('background_video', '',
                             "video of the empty scene to learn the background from, then frozen (read once at "
                             "start-up); '' = a rolling background (median of a ring buffer of frames)", _check_path)


class SegmenterNode(Node):
    """Thin ROS wrapper around :class:`gait_tracker.segmentation.Segmenter`."""

    def __init__(self, **kwargs) -> None:
        super().__init__('gait_segmenter', **kwargs)
        self.params = ConfigParameters(self, SegmenterConfig, on_change=self._reconfigure)
        p = declare_specs(self, (INPUT_QOS, BACKGROUND_VIDEO))
        path = p['background_video']
        self.add_on_set_parameters_callback(self._refuse_background_change)
        self._background = []
        if path:
            try:
                self._background = read_video(path)
            except ImageError as err:
                raise ConfigError(f'background_video: {err.detail}') from None
        self.segmenter = self._make_segmenter(self.params.config)
        # Reliable: compatible with both sensor_data (best effort) and reliable subscribers downstream.
        self.pub = self.create_publisher(Image, names.TOPIC_MASK, QOS_INPUT_RELIABLE)
        self.create_subscription(Image, names.TOPIC_IMAGE, self.on_image, input_qos(p['input_qos']),
                                 event_callbacks=qos_warning_callbacks(self, names.TOPIC_IMAGE))
        self.images = self.masks = self.rejected = 0
        self.diag = Diagnostics(self, 'gait_segmenter', self._diag_values)
        c = self.params.config
        bg = (f'learned from {len(self._background)} frames of {path}' if path else
              f'rolling (median of {c.rolling_frames} frames, one every {c.rolling_period})')
        start_up(self, ('input_qos', 'background_video'), note=f'background: {bg}')

    def _make_segmenter(self, config: SegmenterConfig) -> Segmenter:
        seg = Segmenter(config)
        if self._background:
            try:
                seg.learn_background(self._background)
            except ValueError as err:
                raise ConfigError(f'background_video: {err}') from None
        return seg

    def _refuse_background_change(self, params) -> SetParametersResult:
        for q in params:
            if q.name == BACKGROUND_VIDEO.name:
                return SetParametersResult(successful=False,
                                           reason='background_video is read at start-up; restart the node to change it')
        return SetParametersResult(successful=True)

    def _reconfigure(self, config: SegmenterConfig) -> None:
        self.segmenter = self._make_segmenter(config)
        self.get_logger().info('segmenter parameters changed; background model rebuilt')

    def on_image(self, msg: Image) -> None:
        t0 = time.perf_counter()
        self.images += 1
        try:
            mask = self.segmenter.step(image_msg_to_array(msg))
        except (ImageError, ValueError) as err:
            # No mask for this image: the tracker then treats it as maskless after its sync window.
            self.rejected += 1
            text = f'image {self.images - 1} not segmented: {err}'
            self.get_logger().warning(text, throttle_duration_sec=5.0)
            self.diag.warn(text)
            return
        self.pub.publish(mask_msg(msg.header, mask))
        self.masks += 1
        self.diag.timed(t0)

    def _diag_values(self):
        seg = self.segmenter
        return {'images': self.images, 'masks_out': self.masks, 'rejected': self.rejected,
                'background': seg.source, 'background_frames': seg.background_frames, 'frozen': seg.frozen,
                'gain_bgr': ' '.join(f'{g:.3f}' for g in seg.last_gain)}


def main(args=None) -> int:
    return run_node(SegmenterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
