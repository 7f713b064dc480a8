"""Checked conversion of raw image fields (as in sensor_msgs/Image) to numpy arrays, without ROS."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gait_common.errors import ImageError

if TYPE_CHECKING:
    from typing_extensions import Buffer

#: Encodings that are converted, with their channel count.
SUPPORTED_ENCODINGS = {'mono8': 1, '8uc1': 1, 'bgr8': 3, 'rgb8': 3, 'bgra8': 4, 'rgba8': 4}
#: Largest accepted image side (pixels); larger images are rejected rather than slowing the chain.
MAX_SIDE_PX = 8192


def _check_layout(encoding: str, height: int, width: int, step: int, nbytes: int) -> int:
    enc = encoding.lower()
    if enc not in SUPPORTED_ENCODINGS:
        msg = (f'encoding {encoding!r} is not supported; expected one of '
               f'{", ".join(k for k in SUPPORTED_ENCODINGS if k != "8uc1")}')
        raise ImageError('bad_encoding', msg)
    channels = SUPPORTED_ENCODINGS[enc]
    if height <= 0 or width <= 0:
        raise ImageError('empty_image', f'image is {width}x{height}')
    if height > MAX_SIDE_PX or width > MAX_SIDE_PX:
        raise ImageError('too_large', f'image is {width}x{height}, larger than {MAX_SIDE_PX} px a side')
    if step < width * channels:
        msg = f'step {step} is smaller than width*channels = {width}*{channels}'
        raise ImageError('bad_step', msg)
    if nbytes < step * height:
        msg = f'data has {nbytes} bytes, expected step*height = {step}*{height} = {step * height}'
        raise ImageError('bad_step', msg)
    return channels


def image_to_array(encoding: str, height: int, width: int, step: int, data: Buffer) -> NDArray[np.uint8]:
    """View image bytes as an array, converted to BGR (3 channels) or gray (1 channel).

    Parameters
    ----------
    encoding, height, width, step, data
        The fields of a sensor_msgs/Image; ``data`` is any buffer.

    Returns
    -------
    (H, W) uint8 for mono8, else (H, W, 3) uint8 BGR.

    Raises
    ------
    ImageError
        With ``reason`` one of ``bad_encoding``, ``empty_image``, ``too_large``, ``bad_step``.
    """
    buf = np.frombuffer(memoryview(data), dtype=np.uint8)
    channels = _check_layout(encoding, height, width, step, buf.size)
    rows = buf[: step * height].reshape(height, step)[:, : width * channels]
    enc = encoding.lower()
    if channels == 1:
        return rows.reshape(height, width)
    img = rows.reshape(height, width, channels)
    if enc == 'bgr8':
        return img
    if enc == 'rgb8':
        return img[..., ::-1]
    if enc == 'bgra8':
        return img[..., :3]
    return img[..., 2::-1]  # rgba8 -> bgr


def image_to_gray(encoding: str, height: int, width: int, step: int, data: Buffer) -> NDArray[np.uint8]:
    """The image bytes as (H, W) uint8 gray: :func:`to_gray` of :func:`image_to_array`, without the copy of a
    reversed-channel view (rgb8 and rgba8 are converted from their own channel order; same pixels)."""
    import cv2

    enc = encoding.lower()
    if enc not in ('rgb8', 'rgba8'):
        return to_gray(image_to_array(encoding, height, width, step, data))
    buf = np.frombuffer(memoryview(data), dtype=np.uint8)
    channels = _check_layout(encoding, height, width, step, buf.size)
    img = buf[: step * height].reshape(height, step)[:, : width * channels].reshape(height, width, channels)
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY if enc == 'rgb8' else cv2.COLOR_RGBA2GRAY)
    return np.asarray(gray, dtype=np.uint8)


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 gray from gray or BGR input."""
    if image.ndim == 2:
        return image
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2GRAY)


def mask_to_bool(encoding: str, height: int, width: int, step: int, data: Buffer) -> NDArray[np.bool_]:
    """A person mask (mono8, 0 = background, non-zero = person) as a (H, W) bool array."""
    if encoding.lower() not in ('mono8', '8uc1'):
        raise ImageError('bad_encoding', f'mask encoding {encoding!r} is not mono8')
    mask: NDArray[np.bool_] = image_to_array(encoding, height, width, step, data) != 0
    return mask
