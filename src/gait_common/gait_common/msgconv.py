"""Duck-typed reads of ROS message fields (rclpy or rosbags objects alike) into numpy, and back.

Nothing here imports rclpy: the functions only read and write attributes, so they serve the live
nodes (rclpy messages) and tests (any object with the same fields) alike.
"""

from __future__ import annotations

import array

import numpy as np

from gait_common.images import image_to_array, image_to_gray, mask_to_bool


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def set_stamp(stamp, ns: int) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def image_msg_to_array(msg) -> np.ndarray:
    """sensor_msgs/Image -> (H, W) gray or (H, W, 3) BGR uint8 (raises ImageError)."""
    return image_to_array(msg.encoding, int(msg.height), int(msg.width), int(msg.step), msg.data)


def image_msg_to_gray(msg) -> np.ndarray:
    """sensor_msgs/Image -> (H, W) uint8 gray (raises ImageError)."""
    return image_to_gray(msg.encoding, int(msg.height), int(msg.width), int(msg.step), msg.data)


def mask_msg_to_bool(msg) -> np.ndarray:
    """sensor_msgs/Image mono8 mask -> (H, W) bool (raises ImageError)."""
    return mask_to_bool(msg.encoding, int(msg.height), int(msg.width), int(msg.step), msg.data)


def fill_image_msg(msg, image: np.ndarray, *, encoding: str | None = None) -> None:
    """Fill a sensor_msgs/Image from a uint8 array (mono8 for 2-D, bgr8 for 3-channel) without per-element copies."""
    a = np.ascontiguousarray(image, dtype=np.uint8)
    if a.ndim == 2:
        enc, channels = encoding or 'mono8', 1
    elif a.ndim == 3 and a.shape[2] == 3:
        enc, channels = encoding or 'bgr8', 3
    else:
        msg_ = f'image must have shape (H, W) or (H, W, 3), got {a.shape}'
        raise ValueError(msg_)
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.encoding = enc
    msg.is_bigendian = 0
    msg.step = int(a.shape[1]) * channels
    buf = array.array('B')
    buf.frombytes(a.tobytes() if not a.flags.c_contiguous else a.data.cast('B'))
    msg.data = buf


def camera_from_info(msg, *, height_m: float, pitch_rad: float = 0.0):
    """sensor_msgs/CameraInfo -> CameraModel (raises ConfigError for zero, NaN or missing focal lengths)."""
    from gait_common.camera import CameraModel

    K = np.asarray(msg.k, dtype=float).reshape(3, 3)
    return CameraModel(K, int(msg.width), int(msg.height), height_m=height_m, pitch_rad=pitch_rad)


def camera_info_msg(cam, header):
    """A ``sensor_msgs/CameraInfo`` for ``cam`` (a :class:`gait_common.camera.CameraModel`): plumb_bob, no distortion."""
    from sensor_msgs.msg import CameraInfo

    m = CameraInfo()
    m.header = header
    m.width, m.height = cam.width, cam.height
    m.distortion_model = 'plumb_bob'
    m.d = [0.0] * 5
    m.k = cam.K.ravel().tolist()
    m.r = np.eye(3).ravel().tolist()
    P = np.zeros((3, 4))
    P[:, :3] = cam.K
    m.p = P.ravel().tolist()
    return m
