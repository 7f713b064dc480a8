"""`ros2 run gait_bringup import VIDEO_OR_IMAGE_DIR -o BAG`: footage -> the input bag that `process` and `play` take.

Writes, per frame i, with the same header (stamp ``START + i / fps``, frame_id ``camera``):

- ``/camera/camera_info`` (sensor_msgs/CameraInfo): from ``--camera-info`` (a ROS camera_calibration
  YAML: ``image_width``, ``image_height``, ``camera_matrix``, optional ``distortion_model``,
  ``distortion_coefficients``, ``rectification_matrix``, ``projection_matrix``), else the documented
  default camera ``gait_common.camera.CameraModel.default(width, height)`` (fx = fy = 1.2 * width,
  principal point at the image centre, no distortion);
- ``/camera/image_raw`` (sensor_msgs/Image, bgr8);
- ``/camera/mask`` (sensor_msgs/Image, mono8 0/255): from ``--masks DIR`` (PNG files, non-zero =
  person), else from :class:`gait_tracker.segmentation.Segmenter` (default configuration) with the
  background learned from ``--background VIDEO`` (an empty-scene clip) when given, else built from the
  footage itself in a first pass over it (a temporal median over the frames in which each pixel is
  stable: a person in view from the first frame leaves no ghost). Either way the exposure and white
  balance of each frame are matched to the background before subtraction.

It then reports how plausible the masks look (frames with exactly one person-sized blob, mean mask area
as a fraction of the frame; :class:`gait_tracker.segmentation.MaskQuality`) and warns, saying what to try,
when they look wrong.

The input is a video file (anything ``cv2.VideoCapture`` decodes; fps from the file unless ``--fps``)
or a directory of images (``.png .jpg .jpeg .bmp .tif .tiff``, in natural name order: ``2.png``
before ``10.png``; 25 fps unless ``--fps``). Masks are matched to frames by name (same file stem)
when the input is an image directory whose every frame has a mask of its name, else by sorted order;
their number and size must equal the frames'.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from gait_common import names
from gait_common.camera import CameraModel
from gait_common.errors import ConfigError, GaitError, ImageError
from gait_tracker.segmentation import MASK_FILES, MaskQuality

#: First stamp of imported bags (s since the epoch), as make_bag's: fixed, so an import is reproducible.
START_S = 1_765_000_000
#: Frame rate of image directories without --fps.
DEFAULT_FPS = 25.0
#: Image file suffixes of an image directory.
IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff')
#: frame_id of every imported message.
FRAME_ID = 'camera'


class FootageError(GaitError):
    """The footage, masks, background or camera file cannot be imported; the message says which and why."""


def natural_key(path: Path) -> list:
    """Sort key: digit runs compare as numbers (``frame2`` before ``frame10``)."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r'(\d+)', path.name)]


@dataclass
class Footage:
    """A video file or an image directory, opened and counted (no frame is kept in memory)."""

    path: Path
    kind: str  # 'video' or 'images'
    n_frames: int
    width: int
    height: int
    fps: float | None  # from the video file; None for image directories or unusable values
    files: list[Path] = field(default_factory=list)  # image directory only

    def frames(self) -> Iterator[np.ndarray]:
        """The frames as (H, W, 3) BGR uint8, in order."""
        if self.kind == 'images':
            for i, f in enumerate(self.files):
                img = cv2.imread(str(f), cv2.IMREAD_COLOR)
                if img is None:
                    raise FootageError(f'cannot read image {f} (frame {i})')
                if img.shape[:2] != (self.height, self.width):
                    raise FootageError(f'image {f.name} (frame {i}) is {img.shape[1]}x{img.shape[0]}, '
                                       f'the first image is {self.width}x{self.height}')
                yield img
            return
        cap = cv2.VideoCapture(str(self.path))
        try:
            for _ in range(self.n_frames):
                ok, img = cap.read()
                if not ok:
                    break
                yield img
        finally:
            cap.release()


def open_footage(path: str | Path) -> Footage:
    """Open and count a video file or an image directory (raises FootageError)."""
    p = Path(path)
    if p.is_dir():
        files = sorted((f for f in p.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES),
                       key=natural_key)
        if not files:
            raise FootageError(f'{p} has no images ({" ".join(IMAGE_SUFFIXES)}): zero frames')
        first = cv2.imread(str(files[0]), cv2.IMREAD_COLOR)
        if first is None:
            raise FootageError(f'cannot read image {files[0]} (frame 0)')
        return Footage(p, 'images', len(files), first.shape[1], first.shape[0], None, files)
    if not p.exists():
        raise FootageError(f'input {p} does not exist')
    if not p.is_file():
        raise FootageError(f'input {p} is neither a video file nor a directory of images')
    cap = cv2.VideoCapture(str(p))
    try:
        if not cap.isOpened():
            raise FootageError(f'cannot open {p} as a video (not a format OpenCV can decode)')
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        ok, first = cap.read()
        if not ok:
            raise FootageError(f'video {p} has zero frames (or none that can be decoded)')
        n = 1
        while cap.grab():
            n += 1
    finally:
        cap.release()
    fps_ok = math.isfinite(fps) and 0.0 < fps < 10_000.0
    return Footage(p, 'video', n, first.shape[1], first.shape[0], fps if fps_ok else None)


def match_masks(footage: Footage, mask_dir: str | Path) -> list[Path]:
    """The mask file of each frame (raises FootageError naming what does not match)."""
    d = Path(mask_dir)
    if not d.is_dir():
        raise FootageError(f'--masks {d} is not a directory')
    masks = sorted((f for f in d.iterdir() if f.is_file() and f.suffix.lower() == '.png'), key=natural_key)
    if footage.kind == 'images':
        by_stem = {m.stem: m for m in masks}
        if all(f.stem in by_stem for f in footage.files):
            extra = sorted(set(by_stem) - {f.stem for f in footage.files})
            if extra:
                raise FootageError(f'--masks: {len(masks)} PNG files for {footage.n_frames} frames; '
                                   f'no frame named like {_some(extra)}')
            return [by_stem[f.stem] for f in footage.files]
    if len(masks) != footage.n_frames:
        msg = f'--masks: {len(masks)} PNG files in {d} for {footage.n_frames} frames of {footage.path}'
        if footage.kind == 'images':
            stems = {m.stem for m in masks}
            missing = [f.name for f in footage.files if f.stem not in stems]
            msg += f'; frames without a mask of the same name: {_some(missing)}'
        elif len(masks) < footage.n_frames:
            msg += f' (matched by sorted order: frames {len(masks)}..{footage.n_frames - 1} have no mask)'
        else:
            msg += f' (matched by sorted order: {_some([m.name for m in masks[footage.n_frames:]])} match no frame)'
        raise FootageError(msg)
    return masks


def _some(items: list[str], n: int = 5) -> str:
    return ', '.join(items[:n]) + (f' and {len(items) - n} more' if len(items) > n else '')


def read_mask(path: Path, index: int, width: int, height: int) -> np.ndarray:
    """A mask file as (H, W) bool (non-zero = person), checked against the frame size."""
    m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if m is None:
        raise FootageError(f'cannot read mask {path} (frame {index})')
    if m.shape != (height, width):
        raise FootageError(f'mask {path.name} is {m.shape[1]}x{m.shape[0]}, frame {index} is {width}x{height}')
    return m != 0


def load_camera_info(path: str | Path, width: int, height: int) -> dict:
    """The fields of a ROS camera_calibration YAML, checked against the frame size (raises FootageError)."""
    import yaml

    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise FootageError(f'cannot read --camera-info {p}: {err}') from None
    if not isinstance(data, dict):
        raise FootageError(f'--camera-info {p} is not a camera_calibration YAML mapping')

    def matrix(key: str, n: int, default=None) -> list[float]:
        v = data.get(key)
        if v is None:
            if default is None:
                raise FootageError(f'--camera-info {p}: {key} is missing')
            return default
        vals = v.get('data') if isinstance(v, dict) else v
        try:
            if not isinstance(vals, Iterable):
                raise TypeError
            out = [float(x) for x in vals]
        except (TypeError, ValueError):
            raise FootageError(f'--camera-info {p}: {key} must hold numbers, got {vals!r}') from None
        if (n and len(out) != n) or not all(math.isfinite(x) for x in out):
            raise FootageError(f'--camera-info {p}: {key} must have {n} finite values, got {vals!r}')
        return out

    try:
        w, h = int(data['image_width']), int(data['image_height'])
    except (KeyError, TypeError, ValueError):
        raise FootageError(f'--camera-info {p}: image_width and image_height must be integers') from None
    if (w, h) != (width, height):
        raise FootageError(f'--camera-info {p} is for {w}x{h} images, the frames are {width}x{height}')
    k = matrix('camera_matrix', 9)
    try:
        CameraModel(np.asarray(k).reshape(3, 3), w, h)
    except ConfigError as err:
        raise FootageError(f'--camera-info {p}: {err}') from None
    d = matrix('distortion_coefficients', 0, [])
    r = matrix('rectification_matrix', 9, np.eye(3).ravel().tolist())
    proj = matrix('projection_matrix', 12, (np.hstack([np.asarray(k).reshape(3, 3), np.zeros((3, 1))])).ravel().tolist())
    model = str(data.get('distortion_model') or ('plumb_bob' if len(d) == 5 else 'rational_polynomial'))
    return {'width': w, 'height': h, 'k': k, 'd': d, 'r': r, 'p': proj, 'distortion_model': model}


def _camera_info_from_fields(fields: dict, header):
    from sensor_msgs.msg import CameraInfo

    m = CameraInfo()
    m.header = header
    m.width, m.height = fields['width'], fields['height']
    m.distortion_model = fields['distortion_model']
    m.d, m.k, m.r, m.p = fields['d'], fields['k'], fields['r'], fields['p']
    return m


@dataclass
class ImportSummary:
    """What an import wrote."""

    frames: int = 0
    width: int = 0
    height: int = 0
    fps: float = 0.0
    fps_source: str = ''
    mask_source: str = ''
    camera_source: str = ''
    frames_with_person: int = 0
    mean_mask_px: float = 0.0
    segment_ms_per_frame: float | None = None
    #: Seconds spent building the background from the footage (first pass), when it was.
    background_s: float | None = None
    #: Smallest and largest per-channel (B, G, R) gain of the frames against the background.
    gain_range: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    quality: MaskQuality | None = None
    #: What looks wrong with the masks, the last item what to try (empty when they look plausible).
    warnings: list[str] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    first_stamp_ns: int = 0

    def lines(self) -> list[str]:
        dur = self.frames / self.fps if self.fps else 0.0
        out = [f'frames:       {self.frames} ({self.width}x{self.height}) at {self.fps:g} fps ({self.fps_source}), '
               f'{dur:.2f} s',
               f'masks:        {self.mask_source}']
        if self.quality is not None:
            out.extend(f'              {line}' for line in self.quality.lines())
        out[-1] += f' (mean mask {self.mean_mask_px:.0f} px)'
        if self.gain_range is not None:
            lo, hi = self.gain_range
            out.append('              exposure / white balance against the background: gain ' + ', '.join(
                f'{c} {a:.2f}..{b:.2f}' for c, a, b in zip('BGR', lo, hi, strict=True)))
        if self.segment_ms_per_frame is not None:
            extra = f' (+ {self.background_s:.1f} s to build the background)' if self.background_s is not None else ''
            out.append(f'              segmentation {self.segment_ms_per_frame:.2f} ms/frame{extra}')
        out.append(f'camera_info:  {self.camera_source}')
        s, ns = divmod(self.first_stamp_ns, 1_000_000_000)
        out.append(f'stamps:       {s}.{ns:09d} s + i / {self.fps:g}')
        out.extend(f'{t}: {n}' for t, n in sorted(self.counts.items()))
        return out


def import_footage(source, output, *, masks=None, background=None, fps: float | None = None,
                   camera_info=None, overwrite: bool = False) -> ImportSummary:
    """Write the input bag for ``source`` (see the module docstring). Raises FootageError or BagError.

    Everything that can be checked is checked before the output is created; a failure half-way
    (an unreadable image in a directory) removes the partial output.
    """
    import shutil

    from sensor_msgs.msg import Image
    from std_msgs.msg import Header

    from gait_bringup.bagio import BagWriter
    from gait_common.msgconv import camera_info_msg, fill_image_msg, set_stamp
    from gait_tracker.segmentation import Segmenter, read_video

    footage = open_footage(source)
    w, h = footage.width, footage.height
    summary = ImportSummary(frames=footage.n_frames, width=w, height=h)
    if fps is not None:
        if not (math.isfinite(fps) and fps > 0):
            raise FootageError(f'--fps must be a finite number > 0, got {fps}')
        summary.fps, summary.fps_source = float(fps), '--fps'
    elif footage.fps is not None:
        summary.fps, summary.fps_source = footage.fps, 'from the video'
    else:
        summary.fps = DEFAULT_FPS
        summary.fps_source = 'default' if footage.kind == 'images' else 'default: the video gives none'
    mask_files = None
    segmenter = None
    if masks is not None:
        if background is not None:
            raise FootageError('--background is only used to segment the frames; it has no effect with --masks')
        mask_files = match_masks(footage, masks)
        for i, f in enumerate(mask_files):
            read_mask(f, i, w, h)
        summary.mask_source = f'{len(mask_files)} PNG files from {masks}'
    else:
        segmenter = Segmenter()
        if background is not None:
            try:
                bg = read_video(background)
            except ImageError as err:
                raise FootageError(f'--background: {err.detail}') from None
            if bg[0].shape[:2] != (h, w):
                raise FootageError(f'--background {background} is {bg[0].shape[1]}x{bg[0].shape[0]}, '
                                   f'the frames are {w}x{h}')
            try:
                segmenter.learn_background(bg)
            except ValueError as err:
                raise FootageError(f'--background {background}: {err}') from None
            summary.mask_source = (f'segmenter, background learned from {len(bg)} frames of {background} '
                                   '(the empty scene)')
        else:
            # First pass: the background from the footage itself (frames spread over the whole clip).
            t0 = time.perf_counter()
            stride = max(1, math.ceil(footage.n_frames / segmenter.config.background_max_frames))
            try:
                used = segmenter.background_from_footage(f for i, f in enumerate(footage.frames()) if i % stride == 0)
            except ValueError as err:
                raise FootageError(f'cannot build the background from {source}: {err}') from None
            summary.background_s = time.perf_counter() - t0
            summary.mask_source = (f'segmenter, background built from {used} frames of the footage itself '
                                   '(no --background; the camera must not move)')
    cam_fields = load_camera_info(camera_info, w, h) if camera_info is not None else None
    if cam_fields is None:
        cam = CameraModel.default(w, h)
        summary.camera_source = (f'default camera (fx = fy = {cam.K[0, 0]:g} px = 1.2 x width, principal point '
                                 f'({cam.K[0, 2]:g}, {cam.K[1, 2]:g}), no distortion)')
    else:
        summary.camera_source = f'from {camera_info}'
        if any(abs(x) > 0 for x in cam_fields['d']):
            summary.camera_source += ' (its distortion is written but the pipeline assumes an undistorted image)'

    summary.first_stamp_ns = START_S * 1_000_000_000
    seg_time = 0.0
    area = 0
    quality = MaskQuality()
    gains = []
    out_path = Path(output)
    try:
        with BagWriter(out_path, overwrite=overwrite) as writer:
            for i, frame in enumerate(footage.frames()):
                t = summary.first_stamp_ns + round(i * 1e9 / summary.fps)
                header = Header(frame_id=FRAME_ID)
                set_stamp(header.stamp, t)
                if cam_fields is None:
                    writer.write_ros(names.TOPIC_CAMERA_INFO, camera_info_msg(cam, header), t)
                else:
                    writer.write_ros(names.TOPIC_CAMERA_INFO, _camera_info_from_fields(cam_fields, header), t)
                img = Image()
                img.header = header
                fill_image_msg(img, frame, encoding='bgr8')
                writer.write_ros(names.TOPIC_IMAGE, img, t)
                if mask_files is not None:
                    mask = read_mask(mask_files[i], i, w, h)
                    quality.add(mask)
                else:
                    assert segmenter is not None  # no mask files: the segmenter was made above
                    t0 = time.perf_counter()
                    mask = segmenter.step(frame)
                    seg_time += time.perf_counter() - t0
                    quality.add(mask, segmenter.last_selection)
                    if segmenter.config.compensate_gain:
                        gains.append(segmenter.last_gain)
                m = Image()
                m.header = header
                fill_image_msg(m, mask.astype(np.uint8) * 255)
                writer.write_ros(names.TOPIC_MASK, m, t)
                n_px = int(mask.sum())
                area += n_px
                summary.frames_with_person += n_px > 0
            summary.counts = dict(writer.counts)
    except FootageError:
        if out_path.exists():
            shutil.rmtree(out_path) if out_path.is_dir() else out_path.unlink()
        raise
    written = summary.counts.get('/' + names.TOPIC_IMAGE, 0)
    if written != footage.n_frames:
        # The video decoded fewer frames on the second pass than when counted: report what was written.
        summary.frames = written
    summary.mean_mask_px = area / max(1, summary.frames_with_person)
    if segmenter is not None and written:
        summary.segment_ms_per_frame = 1000 * seg_time / written
    if gains:
        g = np.asarray(gains)
        summary.gain_range = (tuple(g.min(axis=0).tolist()), tuple(g.max(axis=0).tolist()))
    summary.quality = quality
    if segmenter is None:
        summary.warnings = quality.warnings(source=MASK_FILES)
    else:
        model = segmenter.background
        summary.warnings = quality.warnings(source=segmenter.source,
                                            camera_shift_px=model.camera_shift_px if model is not None else None)
    return summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='import', description=__doc__.split('\n\n')[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('source', help='a video file or a directory of images')
    ap.add_argument('-o', '--output', required=True, help='output rosbag2 directory (MCAP)')
    ap.add_argument('--masks', help='directory of PNG masks (non-zero = person), one per frame')
    ap.add_argument('--background', help='video of the empty scene, same camera and place (default: the background '
                    'is built from the footage itself)')
    ap.add_argument('--fps', type=float, help='frame rate (default: the video\'s; 25 for image directories)')
    ap.add_argument('--camera-info', help='ROS camera_calibration YAML (default: the documented default camera)')
    ap.add_argument('--overwrite', action='store_true', help='replace the output if it exists')
    args = ap.parse_args(argv)
    from gait_bringup.bagio import BagError

    try:
        summary = import_footage(args.source, args.output, masks=args.masks, background=args.background,
                                 fps=args.fps, camera_info=args.camera_info, overwrite=args.overwrite)
    except (FootageError, BagError) as err:
        print(f'import: error: {err}', file=sys.stderr)
        return 2
    print(f'input:        {args.source}')
    for line in summary.lines():
        print(line)
    print(f'output:       {args.output}')
    if summary.warnings:
        *problems, advice = summary.warnings
        print(f'import: warning: the masks look wrong: {"; ".join(problems)}', file=sys.stderr)
        print(f'import: warning: {advice}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
