import numpy as np
import pytest

from gait_common.errors import ImageError
from gait_common.images import image_to_array, image_to_gray, mask_to_bool, to_gray


def _img(h=4, w=5, c=3, seed=0):
    return np.random.default_rng(seed).integers(0, 255, size=(h, w, c) if c > 1 else (h, w), dtype=np.uint8)


def test_bgr8_is_returned_as_is():
    a = _img()
    out = image_to_array('bgr8', 4, 5, 15, a.tobytes())
    assert np.array_equal(out, a)


def test_rgb8_is_converted_to_bgr():
    a = _img()
    out = image_to_array('rgb8', 4, 5, 15, a.tobytes())
    assert np.array_equal(out, a[..., ::-1])


@pytest.mark.parametrize('enc,order', [('bgra8', [0, 1, 2]), ('rgba8', [2, 1, 0])])
def test_four_channel_encodings_drop_alpha(enc, order):
    a = _img(c=4)
    out = image_to_array(enc, 4, 5, 20, a.tobytes())
    assert np.array_equal(out, a[..., order])


def test_mono8_with_padded_step():
    a = _img(c=1)
    padded = np.zeros((4, 8), np.uint8)
    padded[:, :5] = a
    out = image_to_array('mono8', 4, 5, 8, padded.tobytes())
    assert np.array_equal(out, a)


@pytest.mark.parametrize('enc', ['16UC1', '32FC1', 'yuv422', 'nonsense'])
def test_unsupported_encodings_are_rejected(enc):
    with pytest.raises(ImageError, match='not supported') as e:
        image_to_array(enc, 4, 5, 20, bytes(80))
    assert e.value.reason == 'bad_encoding'


def test_empty_image():
    with pytest.raises(ImageError) as e:
        image_to_array('mono8', 0, 0, 0, b'')
    assert e.value.reason == 'empty_image'


def test_step_smaller_than_width():
    with pytest.raises(ImageError, match='step') as e:
        image_to_array('bgr8', 4, 5, 10, bytes(40))
    assert e.value.reason == 'bad_step'


def test_data_shorter_than_step_times_height():
    with pytest.raises(ImageError, match='bytes') as e:
        image_to_array('mono8', 4, 5, 5, bytes(19))
    assert e.value.reason == 'bad_step'


def test_huge_image_rejected_before_allocation():
    with pytest.raises(ImageError) as e:
        image_to_array('mono8', 100_000, 10, 10, b'')
    assert e.value.reason == 'too_large'


def test_mask_nonzero_is_person():
    m = np.array([[0, 1], [255, 0]], np.uint8)
    assert mask_to_bool('mono8', 2, 2, 2, m.tobytes()).tolist() == [[False, True], [True, False]]


def test_mask_must_be_mono8():
    with pytest.raises(ImageError, match='mono8'):
        mask_to_bool('bgr8', 1, 1, 3, bytes(3))


@pytest.mark.parametrize('enc,channels', [('rgb8', 3), ('rgba8', 4), ('bgr8', 3), ('bgra8', 4), ('mono8', 1)])
@pytest.mark.parametrize('pad', [0, 3])
def test_gray_straight_from_the_bytes_equals_gray_of_the_bgr_image(enc, channels, pad):
    """``image_to_gray`` converts rgb8 / rgba8 from their own channel order (no copy of a reversed view) and gives
    the pixels ``to_gray(image_to_array(...))`` gives, padded rows (step > width * channels) included."""
    h, w = 7, 9
    step = w * channels + pad
    data = np.random.default_rng(3).integers(0, 256, h * step, dtype=np.uint8).tobytes()
    out = image_to_gray(enc, h, w, step, data)
    assert out.shape == (h, w) and out.dtype == np.uint8
    assert np.array_equal(out, to_gray(image_to_array(enc, h, w, step, data)))


def test_gray_reports_a_bad_layout_like_the_image():
    with pytest.raises(ImageError) as err:
        image_to_gray('rgb8', 4, 5, 15, bytes(10))
    assert err.value.reason == 'bad_step'
