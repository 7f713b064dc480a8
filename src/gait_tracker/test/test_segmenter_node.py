"""gait_segmenter node: in-process with a private Context (no graph traffic), publish captured."""

import cv2
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image

from gait_common.errors import ConfigError
from gait_common.msgconv import fill_image_msg
from gait_tracker.segmenter_node import SegmenterNode

H, W = 96, 128


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=117)
    yield ctx
    rclpy.shutdown(context=ctx)


def _scene(rng, person: bool) -> np.ndarray:
    bg = cv2.GaussianBlur(rng.uniform(0, 1, (H, W, 3)).astype(np.float32), (0, 0), 3.0)
    bg = (80 + 100 * (bg - bg.min()) / (bg.max() - bg.min())).astype(np.uint8)
    if person:
        bg[20:80, 50:70] = 30
    return bg


def _background_video(path, rng) -> str:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), 25.0, (W, H))
    assert vw.isOpened()
    for _ in range(10):
        vw.write(_scene(np.random.default_rng(5), False))
    vw.release()
    return str(path)


def _image(bgr, sec=12, nanosec=345, encoding=None) -> Image:
    msg = Image()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = 'camera'
    fill_image_msg(msg, bgr, encoding=encoding)
    return msg


def _node(context, **params):
    node = SegmenterNode(context=context,
                         parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    sent = []
    node.pub.publish = sent.append
    return node, sent


def test_mask_has_the_image_header_and_is_mono8_0_255(context, tmp_path):
    rng = np.random.default_rng(0)
    node, sent = _node(context, background_video=_background_video(tmp_path / 'bg.avi', rng))
    try:
        assert node.segmenter.frozen and node.segmenter.background_frames == 10
        assert node.segmenter.source == 'clip'
        img = _image(_scene(np.random.default_rng(5), True), sec=12, nanosec=345)
        node.on_image(img)
        (m,) = sent
        assert m.header.stamp.sec == 12 and m.header.stamp.nanosec == 345
        assert m.header.frame_id == 'camera'
        assert (m.encoding, m.height, m.width, m.step) == ('mono8', H, W, W)
        a = np.frombuffer(bytes(m.data), np.uint8).reshape(H, W)
        assert set(np.unique(a)) <= {0, 255}
        person = np.zeros((H, W), bool)
        person[20:80, 50:70] = True
        got = a > 0
        assert (got & person).sum() / (got | person).sum() > 0.8
    finally:
        node.destroy_node()


def _walker_scene(i: int) -> tuple[np.ndarray, np.ndarray]:
    """The textured scene with a dark person 12 px wide at column 10 + 3 i (in view from frame 0)."""
    img = _scene(np.random.default_rng(5), False)
    person = np.zeros((H, W), bool)
    person[20:80, 10 + 3 * i:22 + 3 * i] = True
    img[person] = 30
    return img, person


def test_without_a_background_video_a_rolling_background_forgets_the_first_frames(context):
    node, sent = _node(context, rolling_frames=5, rolling_period=2)
    try:
        assert node.segmenter.source == 'none'
        for i in range(30):
            img, person = _walker_scene(i)
            node.on_image(_image(img, sec=i))
        assert node.segmenter.source == 'rolling' and not node.segmenter.frozen
        assert node.segmenter.background_frames == 5
        got = np.frombuffer(bytes(sent[-1].data), np.uint8).reshape(H, W) > 0
        start = _walker_scene(0)[1]
        assert not (got & start).any()  # no ghost where he stood at the start
        assert (got & person).sum() / (got | person).sum() > 0.8
        values = node._diag_values()
        assert values['background'] == 'rolling' and values['background_frames'] == 5
    finally:
        node.destroy_node()


def test_bad_image_publishes_nothing_and_is_counted(context):
    node, sent = _node(context)
    try:
        bad = Image(height=4, width=4, encoding='32FC1', step=16, data=bytes(64))
        node.on_image(bad)
        assert sent == [] and node.rejected == 1
        node.on_image(_image(np.zeros((H, W, 3), np.uint8)))
        assert len(sent) == 1 and node.masks == 1
    finally:
        node.destroy_node()


def test_missing_background_video_is_a_config_error(context, tmp_path):
    with pytest.raises(ConfigError, match='background_video: video .*nope.avi does not exist'):
        SegmenterNode(context=context,
                      parameter_overrides=[Parameter('background_video', value=str(tmp_path / 'nope.avi'))])


def test_invalid_config_parameter_is_refused(context):
    with pytest.raises(ConfigError, match='open_px'):
        SegmenterNode(context=context, parameter_overrides=[Parameter('open_px', value=4)])


def test_parameter_change_rebuilds_the_segmenter(context):
    node, _ = _node(context)
    try:
        old = node.segmenter
        assert node.set_parameters([Parameter('close_px', value=9)])[0].successful
        assert node.segmenter is not old and node.segmenter.config.close_px == 9
        assert not node.set_parameters([Parameter('close_px', value=8)])[0].successful
        assert node.segmenter.config.close_px == 9
        assert not node.set_parameters([Parameter('background_video', value='/x.avi')])[0].successful
    finally:
        node.destroy_node()
