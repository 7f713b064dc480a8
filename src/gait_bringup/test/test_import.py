"""`import`: footage (video or image directory, masks or segmenter) -> input bag; read back and checked."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image

from gait_bringup.bagio import read_raw
from gait_bringup.import_footage import START_S, FootageError, import_footage, main

H, W = 96, 128
DATA = Path(__file__).resolve().parents[3] / '..' / 'shared' / 'data'
CASIA = DATA / 'casia_b_090'


def _scene(i: int | None, rng, *, seed: int = 99, gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A textured static scene; a dark box walking right when ``i`` is a frame index (None = empty)."""
    t = cv2.GaussianBlur(np.random.default_rng(seed).uniform(0, 1, (H, W, 3)).astype(np.float32), (0, 0), 3.0)
    img = (80 + 120 * (t - t.min()) / (t.max() - t.min()))
    mask = np.zeros((H, W), bool)
    if i is not None:
        x = 20 + 4 * i
        mask[25:85, x:x + 18] = True
        img[mask] = 30
    img = np.clip(img * gain + rng.normal(0, 1.5, img.shape), 0, 255).astype(np.uint8)
    return img, mask


def _video(path, n, *, fps=10.0, person=True, seed=99, gain=1.0):
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps, (W, H))
    assert vw.isOpened(), 'OpenCV cannot write MJPG'
    rng = np.random.default_rng(1)
    masks = []
    for i in range(n):
        img, m = _scene(i if person else None, rng, seed=seed, gain=gain)
        vw.write(img)
        masks.append(m)
    vw.release()
    return path, masks


def _image_dir(d: Path, n: int, *, mask_dir: Path | None = None, mask_names=None):
    d.mkdir()
    rng = np.random.default_rng(2)
    masks = []
    for i in range(n):
        img, m = _scene(i, rng)
        cv2.imwrite(str(d / f'{i:05d}.png'), img)
        masks.append(m)
        if mask_dir is not None:
            mask_dir.mkdir(exist_ok=True)
            name = mask_names[i] if mask_names else f'{i:05d}.png'
            cv2.imwrite(str(mask_dir / name), m.astype(np.uint8) * 255)
    return d, masks


def _read(bag):
    out = {}
    types = {'/camera/image_raw': Image, '/camera/mask': Image, '/camera/camera_info': CameraInfo}
    for topic, _, t, raw in read_raw(bag):
        out.setdefault(topic, []).append((t, deserialize_message(raw, types[topic])))
    return out


def _ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _arr(msg) -> np.ndarray:
    ch = 3 if msg.encoding == 'bgr8' else 1
    return np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.width, ch).squeeze()


def _iou(a, b):
    return (a & b).sum() / max(1, (a | b).sum())


def test_video_with_background_clip(tmp_path):
    video, truth = _video(tmp_path / 'walk.avi', 12, fps=10.0)
    bg, _ = _video(tmp_path / 'empty.avi', 15, person=False)
    s = import_footage(video, tmp_path / 'bag', background=bg)
    assert s.frames == 12 and (s.width, s.height) == (W, H) and s.fps == 10.0
    assert 'background learned from 15 frames' in s.mask_source
    got = _read(tmp_path / 'bag')
    assert {k: len(v) for k, v in got.items()} == {'/camera/image_raw': 12, '/camera/mask': 12,
                                                  '/camera/camera_info': 12}
    start = START_S * 1_000_000_000
    for i in range(12):
        (ti, img), (tm, mask), (tc, info) = got['/camera/image_raw'][i], got['/camera/mask'][i], \
            got['/camera/camera_info'][i]
        assert _ns(img) == _ns(mask) == _ns(info) == ti == tm == tc == start + i * 100_000_000
        assert img.header.frame_id == mask.header.frame_id == 'camera'
        assert img.encoding == 'bgr8' and _arr(img).shape == (H, W, 3)
        assert mask.encoding == 'mono8'
        m = _arr(mask)
        assert set(np.unique(m)) <= {0, 255}
        assert _iou(m > 0, truth[i]) > 0.8
    info = got['/camera/camera_info'][0][1]
    assert (info.width, info.height) == (W, H)
    assert np.allclose(np.asarray(info.k).reshape(3, 3), [[1.2 * W, 0, W / 2], [0, 1.2 * W, H / 2], [0, 0, 1]])


def test_video_without_background_builds_it_from_the_footage(tmp_path):
    video, truth = _video(tmp_path / 'walk.avi', 16)  # the box is in view from frame 0
    s = import_footage(video, tmp_path / 'bag', fps=50.0)
    assert 'built from 16 frames of the footage itself' in s.mask_source
    assert s.fps == 50.0 and s.fps_source == '--fps' and s.background_s is not None
    got = _read(tmp_path / 'bag')
    stamps = [_ns(m) for _, m in got['/camera/mask']]
    assert np.all(np.diff(stamps) == 20_000_000)
    assert stamps == [_ns(m) for _, m in got['/camera/image_raw']]
    masks = [_arr(m) > 0 for _, m in got['/camera/mask']]
    for i, m in enumerate(masks):
        assert _iou(m, truth[i]) > 0.8, i
        if i >= 5:  # the box has left where it stood at the start: no ghost there
            assert not (m & truth[0]).any(), i
    assert s.warnings == [] and s.quality.one_person == 16


def test_background_clip_of_another_exposure_is_compensated(tmp_path):
    video, truth = _video(tmp_path / 'walk.avi', 10)
    bg, _ = _video(tmp_path / 'empty.avi', 15, person=False, gain=0.8)  # recorded darker
    s = import_footage(video, tmp_path / 'bag', background=bg)
    masks = [_arr(m) > 0 for _, m in _read(tmp_path / 'bag')['/camera/mask']]
    assert min(_iou(m, t) for m, t in zip(masks, truth, strict=True)) > 0.8
    lo, hi = s.gain_range
    assert all(1.2 < g < 1.3 for g in lo + hi), s.gain_range
    assert s.warnings == []
    assert any('gain B 1.2' in line for line in s.lines())


def test_masks_that_look_wrong_are_reported_with_what_to_try(tmp_path, capsys):
    video, _ = _video(tmp_path / 'walk.avi', 8)
    other, _ = _video(tmp_path / 'other.avi', 10, person=False, seed=7)  # the empty scene of another place
    argv = [str(video), '--background', str(other), '-o', str(tmp_path / 'bag')]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert 'one person-sized blob in 0/8 frames' in out
    assert 'import: warning: the masks look wrong: the masks cover' in err
    assert 'import: warning: what to try: the --background clip must show the same place' in err
    assert '--masks' in err
    # A good import prints no warning.
    good, _ = _video(tmp_path / 'empty.avi', 10, person=False)
    assert main([str(video), '--background', str(good), '-o', str(tmp_path / 'bag2')]) == 0
    out, err = capsys.readouterr()
    assert 'warning' not in err and 'one person-sized blob in 8/8 frames' in out


def test_mask_files_that_look_wrong_are_reported(tmp_path):
    frames, _ = _image_dir(tmp_path / 'img', 4)
    (tmp_path / 'masks').mkdir()
    for i in range(4):
        m = np.zeros((H, W), np.uint8)
        m[:, : W // 2 + 10] = 255
        cv2.imwrite(str(tmp_path / 'masks' / f'{i:05d}.png'), m)
    s = import_footage(frames, tmp_path / 'bag', masks=tmp_path / 'masks')
    assert s.quality.one_person == 0 and s.quality.mean_area_fraction > 0.5
    assert 'cover 58 %' in s.warnings[0] and s.warnings[-1].startswith('what to try: check the mask files')


def test_image_dir_with_masks_matched_by_name(tmp_path):
    frames, truth = _image_dir(tmp_path / 'img', 5, mask_dir=tmp_path / 'masks')
    s = import_footage(frames, tmp_path / 'bag', masks=tmp_path / 'masks')
    assert s.fps == 25.0 and s.frames == 5 and s.frames_with_person == 5
    assert s.quality.one_person == 5 and s.warnings == []
    got = _read(tmp_path / 'bag')
    for i, (_, m) in enumerate(got['/camera/mask']):
        assert np.array_equal(_arr(m) > 0, truth[i])
        assert _ns(m) == _ns(got['/camera/image_raw'][i][1]) == START_S * 1_000_000_000 + i * 40_000_000
    img0 = cv2.imread(str(frames / '00000.png'))
    assert np.array_equal(_arr(got['/camera/image_raw'][0][1]), img0)


def test_masks_matched_by_sorted_order_and_natural_sort(tmp_path):
    frames, truth = _image_dir(tmp_path / 'img', 11, mask_dir=tmp_path / 'masks',
                               mask_names=[f'm{i}.png' for i in range(11)])  # m10 sorts after m9
    import_footage(frames, tmp_path / 'bag', masks=tmp_path / 'masks')
    got = _read(tmp_path / 'bag')
    for i, (_, m) in enumerate(got['/camera/mask']):
        assert np.array_equal(_arr(m) > 0, truth[i])


def test_camera_info_yaml(tmp_path):
    frames, _ = _image_dir(tmp_path / 'img', 2, mask_dir=tmp_path / 'masks')
    yml = tmp_path / 'cam.yaml'
    yml.write_text(f"""image_width: {W}
image_height: {H}
camera_name: test
camera_matrix: {{rows: 3, cols: 3, data: [200.0, 0, 60.5, 0, 201.0, 47.5, 0, 0, 1]}}
distortion_model: plumb_bob
distortion_coefficients: {{rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}}
rectification_matrix: {{rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}}
projection_matrix: {{rows: 3, cols: 4, data: [200.0, 0, 60.5, 0, 0, 201.0, 47.5, 0, 0, 0, 1, 0]}}
""")
    import_footage(frames, tmp_path / 'bag', masks=tmp_path / 'masks', camera_info=yml)
    info = _read(tmp_path / 'bag')['/camera/camera_info'][1][1]
    assert list(info.k) == [200.0, 0, 60.5, 0, 201.0, 47.5, 0, 0, 1]
    assert info.distortion_model == 'plumb_bob' and len(info.d) == 5
    assert _ns(info) == START_S * 1_000_000_000 + 40_000_000
    yml.write_text(yml.read_text().replace(f'image_width: {W}', 'image_width: 640'))
    with pytest.raises(FootageError, match=f'for 640x{H} images, the frames are {W}x{H}'):
        import_footage(frames, tmp_path / 'bag2', masks=tmp_path / 'masks', camera_info=yml)
    yml.write_text(f'image_width: {W}\nimage_height: {H}\ncamera_matrix: {{data: [0, 0, 1, 0, 0, 1, 0, 0, 1]}}\n')
    with pytest.raises(FootageError, match='focal lengths'):
        import_footage(frames, tmp_path / 'bag3', masks=tmp_path / 'masks', camera_info=yml)


def _main_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('import: error: ') and 'Traceback' not in err
    return err


def test_errors_are_clear_and_leave_no_output(tmp_path, capsys):
    out = str(tmp_path / 'bag')
    assert 'does not exist' in _main_error(capsys, [str(tmp_path / 'nope.avi'), '-o', out])
    junk = tmp_path / 'junk.avi'
    junk.write_bytes(b'not a video at all' * 100)
    err = _main_error(capsys, [str(junk), '-o', out])
    assert 'junk.avi' in err and ('cannot open' in err or 'zero frames' in err)
    (tmp_path / 'empty').mkdir()
    assert 'zero frames' in _main_error(capsys, [str(tmp_path / 'empty'), '-o', out])
    frames, _ = _image_dir(tmp_path / 'img', 4, mask_dir=tmp_path / 'masks')
    (tmp_path / 'masks' / '00003.png').unlink()
    err = _main_error(capsys, [str(frames), '--masks', str(tmp_path / 'masks'), '-o', out])
    assert '3 PNG files' in err and '4 frames' in err and '00003.png' in err
    cv2.imwrite(str(tmp_path / 'masks' / '00003.png'), np.zeros((H + 1, W), np.uint8))
    err = _main_error(capsys, [str(frames), '--masks', str(tmp_path / 'masks'), '-o', out])
    assert f'mask 00003.png is {W}x{H + 1}, frame 3 is {W}x{H}' in err
    bg, _ = _video(tmp_path / 'bg.avi', 3, person=False)
    err = _main_error(capsys, [str(frames), '--masks', str(tmp_path / 'masks'), '--background', str(bg), '-o', out])
    assert '--background' in err
    assert '--fps' in _main_error(capsys, [str(frames), '--fps', '0', '-o', out])
    assert not Path(out).exists()


def test_video_mask_count_mismatch_names_the_frames(tmp_path):
    video, truth = _video(tmp_path / 'walk.avi', 5)
    (tmp_path / 'masks').mkdir()
    for i in range(3):
        cv2.imwrite(str(tmp_path / 'masks' / f'{i}.png'), truth[i].astype(np.uint8) * 255)
    with pytest.raises(FootageError, match=r'3 PNG files .* for 5 frames .*frames 3\.\.4 have no mask'):
        import_footage(video, tmp_path / 'bag', masks=tmp_path / 'masks')


def test_background_of_another_size_is_refused(tmp_path):
    video, _ = _video(tmp_path / 'walk.avi', 3)
    vw = cv2.VideoWriter(str(tmp_path / 'bg.avi'), cv2.VideoWriter_fourcc(*'MJPG'), 10.0, (64, 48))
    for _ in range(3):
        vw.write(np.zeros((48, 64, 3), np.uint8))
    vw.release()
    with pytest.raises(FootageError, match=f'is 64x48, the frames are {W}x{H}'):
        import_footage(video, tmp_path / 'bag', background=tmp_path / 'bg.avi')


def test_existing_output_needs_overwrite(tmp_path, capsys):
    frames, _ = _image_dir(tmp_path / 'img', 2, mask_dir=tmp_path / 'masks')
    argv = [str(frames), '--masks', str(tmp_path / 'masks'), '-o', str(tmp_path / 'bag')]
    assert main(argv) == 0
    assert 'frames:       2' in capsys.readouterr().out
    assert 'exists' in _main_error(capsys, argv)
    assert main([*argv, '--overwrite']) == 0


def test_unreadable_image_mid_directory_removes_the_partial_bag(tmp_path):
    frames, _ = _image_dir(tmp_path / 'img', 4)
    (frames / '00002.png').write_bytes(b'broken')
    with pytest.raises(FootageError, match='cannot read image .*00002.png'):
        import_footage(frames, tmp_path / 'bag')
    assert not (tmp_path / 'bag').exists()


def _need_casia():
    if not CASIA.is_dir():
        pytest.skip(f'real data not found at {CASIA.resolve()} (../shared/data is not part of the repo)')


def _casia_masks(tmp_path, name, **kwargs):
    s = import_footage(CASIA / '001-nm-01-090.avi', tmp_path / name, **kwargs)
    got = _read(tmp_path / name)
    assert [_ns(m) for _, m in got['/camera/mask']] == [_ns(m) for _, m in got['/camera/image_raw']]
    return s, [_arr(m) > 0 for _, m in got['/camera/mask']]


@pytest.mark.data
def test_casia_walk_with_the_empty_room_clip(tmp_path):
    _need_casia()
    s, masks = _casia_masks(tmp_path, 'bag', background=CASIA / '001-bkgrd-090.avi')
    assert (s.frames, s.width, s.height, s.fps) == (106, 320, 240, 25.0)
    assert s.warnings == [] and s.quality.one_person_fraction > 0.95
    # The room is empty until the walker enters at the right (frame ~37).
    assert not any(m.any() for m in masks[:35])
    # Fully in view (frames 46..98): one person-sized silhouette about 140 px tall, feet on the floor
    # (rows 187-195), nothing of the wall or the floor's shadows.
    for i in range(46, 99):
        ys, xs = np.nonzero(masks[i])
        assert 2000 < masks[i].sum() < 5500, i
        assert 125 <= ys.max() - ys.min() + 1 <= 155, i
        assert 180 <= ys.max() <= 205, i
        assert xs.max() - xs.min() < 90, i


@pytest.mark.data
def test_casia_walk_with_a_darkened_clip_and_with_none_gives_the_same_masks(tmp_path):
    _need_casia()
    from gait_tracker.segmentation import read_video

    clip = read_video(CASIA / '001-bkgrd-090.avi')
    dark = tmp_path / 'dark.avi'
    vw = cv2.VideoWriter(str(dark), cv2.VideoWriter_fourcc(*'FFV1'), 25.0, (320, 240))
    assert vw.isOpened(), 'OpenCV cannot write FFV1'
    for f in clip:
        vw.write(np.clip(np.rint(f * np.float32(0.85)), 0, 255).astype(np.uint8))
    vw.release()
    _, ref = _casia_masks(tmp_path, 'ref', background=CASIA / '001-bkgrd-090.avi')
    for name, kwargs in (('dark', {'background': dark}), ('none', {})):
        s, masks = _casia_masks(tmp_path, name, **kwargs)
        assert s.warnings == [], name
        ious = [_iou(a, b) for a, b in zip(masks, ref, strict=True) if a.any() or b.any()]
        assert np.mean(ious) > 0.95 and min(ious) > 0.8, (name, np.mean(ious), min(ious))
