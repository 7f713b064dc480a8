"""Message-level fitter stage: GaitCycle + masks in; JointState, model mask and FrameStatus out.

No rclpy graph: the live node and the offline pipeline drive this same object.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sensor_msgs.msg import Image, JointState

from gait_common import names
from gait_common.camera import CameraModel
from gait_common.errors import ConfigError, ImageError
from gait_common.msgconv import camera_from_info, fill_image_msg, mask_msg_to_bool, set_stamp, stamp_to_ns
from gait_common.streamcheck import CLOCK_JUMP, StampCheck, StampCheckConfig
from gait_common.sync import StampSync, SyncConfig
from gait_fitter.fitting import (
    CycleInfo,
    FitInput,
    FitResult,
    FitterConfig,
    FootprintInfo,
    GaitFitter,
    KeyFrameInfo,
)
from gait_fitter.render import warm_up
from gait_msgs.msg import FrameStatus


@dataclass
class FitterCounters:
    frames: int = 0
    fitted: int = 0
    resets: int = 0
    rqi_sum: float = 0.0
    by_reason: dict[str, int] = field(default_factory=dict)


@dataclass
class FitterOutputs:
    """What one call produced, in publication order (one status per frame; joint states for fitted ones)."""

    joint_states: list[JointState] = field(default_factory=list)
    model_masks: list[Image] = field(default_factory=list)
    statuses: list[FrameStatus] = field(default_factory=list)
    markers: list = field(default_factory=list)
    #: The URDF of the fitted body, when it changed (latched by the node).
    robot_description: str | None = None

    def extend(self, other: FitterOutputs) -> None:
        self.joint_states += other.joint_states
        self.model_masks += other.model_masks
        self.statuses += other.statuses
        self.markers += other.markers
        self.robot_description = other.robot_description or self.robot_description


def cycle_info(msg) -> CycleInfo:
    """gait_msgs/GaitCycle -> CycleInfo."""
    kfs = tuple(KeyFrameInfo(int(k.frame_index), stamp_to_ns(k.header.stamp)) for k in msg.key_frames)
    fps = tuple(
        FootprintInfo(int(f.peak_frame_index), stamp_to_ns(f.header.stamp),
                      (float(f.image_point.x), float(f.image_point.y)), int(f.first_frame_index),
                      int(f.last_frame_index),
                      (float(f.floor_position.x), float(f.floor_position.y)) if f.has_floor_position else None)
        for f in msg.footprints)
    hp = float(msg.half_period_s)
    return CycleInfo(kfs, fps, hp if math.isfinite(hp) and hp > 0 else None)


class FitterProcessor:
    """Times the motion model by the key frames, tunes it, and turns the results into messages."""

    def __init__(self, config: FitterConfig | None = None, *, sync: SyncConfig | None = None,
                 stamps: StampCheckConfig | None = None, camera_height_m: float = 1.0,
                 camera_pitch_rad: float = 0.0, publish_model_mask: bool = True,
                 publish_markers: bool = False) -> None:
        warm_up()  # the render kernels compiled or loaded before the first frame, not during it
        self.config = config or FitterConfig()
        #: See :meth:`stream_to`.
        self.emit: Callable[[FitterOutputs], None] | None = None
        self._ready: list[FitResult] = []  # released in this call, not yet converted
        self.fitter = self._new_fitter(self.config)
        self.sync = StampSync(sync)
        self.stamps = StampCheck(stamps)
        self.camera_height_m = camera_height_m
        self.camera_pitch_rad = camera_pitch_rad
        self.publish_model_mask = publish_model_mask
        self.publish_markers = publish_markers
        self._markers: tuple[Any, Any] | None = None  # (body, its BodyMarkers)
        #: Standing height (m) of the body whose URDF was last handed out; the URDF follows the fit.
        self._urdf_height: float | None = None
        self.camera_error = ''
        self._camera_key: tuple[tuple[float, ...], int, int] | None = None
        #: The camera of the last valid camera_info (None: the default camera); it survives a reconfigure.
        self._camera: CameraModel | None = None
        self.counters = FitterCounters()
        self._headers: dict[int, Any] = {}  # frame index -> std_msgs/Header
        self.last_reset_reason = ''
        #: Stamps of masks the node dropped at its queue cap (bounded; written by the subscription thread).
        self._dropped_masks: OrderedDict[int, None] = OrderedDict()
        self._dropped_lock = threading.Lock()

    def stream_to(self, emit: Callable[[FitterOutputs], None] | None) -> None:
        """Hand the frames a key frame releases to ``emit`` one by one, as each is fitted, instead of all at
        once in what the call returns (which then holds only what comes after them). What ``emit`` gets and
        what the calls return are, in order, the outputs the calls alone would return. None: no streaming."""
        self.emit = emit
        self.fitter.sink = self._stream if emit is not None else None

    def _new_fitter(self, config: FitterConfig, camera: CameraModel | None = None) -> GaitFitter:
        fitter = GaitFitter(config, camera=camera)
        fitter.sink = self._stream if self.emit is not None else None
        return fitter

    def _stream(self, results: list[FitResult]) -> None:
        ready, self._ready = self._ready + list(results), []
        assert self.emit is not None, 'the sink is set only with emit'
        self.emit(self._convert(ready))

    def on_camera_info(self, msg) -> None:
        key = (tuple(float(v) for v in msg.k), int(msg.width), int(msg.height))
        if key == self._camera_key:
            return
        self._camera_key = key
        try:
            cam = camera_from_info(msg, height_m=self.camera_height_m, pitch_rad=self.camera_pitch_rad)
        except ConfigError as err:
            self.camera_error = f'camera_info ignored, using the default camera: {err}'
            return
        self.camera_error = ''
        self._camera = cam
        self.fitter.set_camera(cam)

    @property
    def pending(self) -> int:
        """Cycles waiting for their mask."""
        return self.sync.pending

    def reconfigure(self, config: FitterConfig) -> FitterOutputs:
        """Fit with ``config`` from now on; returns what the old fitter still held.

        The frames the old fitter holds (before the first key frame, or while its searches run) are
        released first, with the old parameters (fitted, or skipped as ``no_gait_cycle``), so each frame
        still gets its one status. Then fitting restarts with ``config``: key frames, footprints and tuned
        factors are forgotten; the camera from camera_info is kept. Cycles waiting for their mask stay and
        go to the new fitter. ``robot_description`` is set when the new body's height differs.
        """
        out = self._convert(self.fitter.flush())
        for st in out.statuses:
            if st.reason == 'no_gait_cycle':
                st.detail = 'parameters changed before the first key frame'
        self.config = config
        self.fitter = self._new_fitter(config, self._camera)
        if self._urdf_height is not None and \
                abs(round(float(self.fitter.person_height_m), 2) - self._urdf_height) >= 0.02:
            out.robot_description = self.robot_description()
        return out

    def on_cycle(self, msg, *, shed: bool = False) -> FitterOutputs:
        """Accept one GaitCycle. ``shed=True`` (overload) reports the frame as ``shed`` without fitting it."""
        if shed and msg.status == 'ok':
            msg.status = 'shed'
            msg.detail = 'dropped under overload: the fitter was behind by more than max_backlog_frames'
        out = FitterOutputs()
        stamp = stamp_to_ns(msg.header.stamp)
        if self.stamps.check(stamp) == CLOCK_JUMP:
            out.extend(self._convert(self._release(self.sync.flush()) + self.fitter.flush()))
            self.sync.reset(keep_near_ns=stamp, span_ns=self.stamps.config.clock_jump_ns)
            self.fitter.reset()
            self.counters.resets += 1
            self.last_reset_reason = f'clock jumped back to {stamp} ns at frame {msg.frame_index}; fitter reset'
            if self.emit is not None:  # (what follows may be streamed: these go first)
                self.emit(out)
                out = FitterOutputs()
        out.extend(self._convert(self._release(self.sync.add_primary(stamp, msg))))
        return out

    def note_dropped_mask(self, stamp_ns: int) -> None:
        """The node dropped the mask with this stamp (input queue at its cap, overload): its frame then comes
        out ``shed`` with that reason, not ``no_mask``. Thread-safe; the last 1000 stamps are remembered."""
        with self._dropped_lock:
            self._dropped_masks[int(stamp_ns)] = None
            while len(self._dropped_masks) > 1000:
                self._dropped_masks.popitem(last=False)

    def _mask_was_dropped(self, stamp_ns: int) -> bool:
        with self._dropped_lock:
            if int(stamp_ns) not in self._dropped_masks:
                return False
            del self._dropped_masks[int(stamp_ns)]
            return True

    def on_mask(self, msg) -> FitterOutputs:
        return self._convert(self._release(self.sync.add_mask(stamp_to_ns(msg.header.stamp), msg)))

    def flush_masks(self) -> FitterOutputs:
        """Release frames waiting for a mask that did not come (live mask timeout); the fitter keeps its hold."""
        return self._convert(self._release(self.sync.flush()))

    def flush(self) -> FitterOutputs:
        """End of stream: release everything, including frames held for the first key frame."""
        return self._convert(self._release(self.sync.flush()) + self.fitter.flush())

    # -- internals ---------------------------------------------------------------------------------
    def _release(self, released) -> list[FitResult]:
        for stamp, cycle, mask_msg in released:
            self._headers[int(cycle.frame_index)] = cycle.header
            status, detail = cycle.status, cycle.detail
            mask = None
            if status == 'ok':
                if mask_msg is None and self._mask_was_dropped(stamp):
                    status, detail = 'shed', ('dropped under overload: its mask was refused at the fitter\'s '
                                              'input queue cap')
                elif mask_msg is None:
                    status, detail = 'no_mask', 'no mask with this stamp arrived within the sync window'
                else:
                    try:
                        mask = mask_msg_to_bool(mask_msg)
                    except ImageError as err:
                        status, detail = err.reason, 'mask: ' + err.detail
            inp = FitInput(int(cycle.frame_index), stamp, mask, cycle_info(cycle), status, detail)
            # A streaming step hands what is ready before its own frames to emit and empties the list: take its
            # returned rest first (``self._ready += step(...)`` would extend the list from before the call).
            rest = self.fitter.step(inp)
            self._ready.extend(rest)
        results, self._ready = self._ready, []
        return results

    def robot_description(self) -> str:
        """URDF of the body currently fitted (the default body before any fit)."""
        from gait_fitter.urdf import make_urdf

        self._urdf_height = round(float(self.fitter.person_height_m), 2)
        return make_urdf(self.fitter.body)

    def _convert(self, results: list[FitResult]) -> FitterOutputs:
        out = FitterOutputs()
        for r in results:
            header = self._headers.pop(r.frame_index, None)
            out.statuses.append(self.status_msg(r, header))
            self.counters.frames += 1
            self.counters.by_reason[r.reason] = self.counters.by_reason.get(r.reason, 0) + 1
            if not r.fitted:
                continue
            assert r.pose is not None, 'a fitted result carries its pose'
            self.counters.fitted += 1
            self.counters.rqi_sum += float(r.rqi)
            js = JointState()
            js.header.stamp = header.stamp if header is not None else js.header.stamp
            if header is None:
                set_stamp(js.header.stamp, r.stamp_ns)
            js.header.frame_id = names.GROUND_FRAME
            js.name = list(names.JOINT_NAMES)
            js.position = [float(v) for v in r.pose]
            out.joint_states.append(js)
            if self.publish_model_mask and r.model_mask is not None:
                img = Image()
                img.header = header if header is not None else js.header
                fill_image_msg(img, r.model_mask.astype(np.uint8) * 255)
                out.model_masks.append(img)
            if self.publish_markers:
                out.markers.append(self._body_markers().make(r.pose, js.header.stamp))
        if results and self._urdf_height is not None \
                and abs(round(float(self.fitter.person_height_m), 2) - self._urdf_height) >= 0.02:
            out.robot_description = self.robot_description()
        return out

    def _body_markers(self):
        from gait_fitter.markers import BodyMarkers

        body = self.fitter.body
        if self._markers is None or self._markers[0] is not body:
            self._markers = (body, BodyMarkers(body))
        return self._markers[1]

    @staticmethod
    def status_msg(r: FitResult, header=None) -> FrameStatus:
        """The FrameStatus of one result (stamped with ``header``, else with the result's stamp)."""
        m = FrameStatus()
        if header is not None:
            m.header = header
        else:
            set_stamp(m.header.stamp, r.stamp_ns)
        m.frame_index = int(r.frame_index)
        m.outcome = FrameStatus.OUTCOME_FITTED if r.fitted else FrameStatus.OUTCOME_SKIPPED
        m.reason = r.reason
        m.detail = r.detail
        m.timing = r.timing
        for name in ('rqi', 'phase', 'kappa', 'knee_scale', 'shoulder_scale', 'elbow_scale', 'person_height_m',
                     'shoulder_offset', 'hip_offset', 'knee_offset', 'trunk_lean', 'knee_scale_sd',
                     'shoulder_scale_sd', 'elbow_scale_sd', 'shoulder_offset_sd', 'hip_offset_sd', 'knee_offset_sd',
                     'trunk_lean_sd', 'kappa_sd'):
            v = getattr(r, name)
            setattr(m, name, float(v) if v is not None else math.nan)
        m.prev_key_frame_index = int(r.prev_key_frame_index)
        m.next_key_frame_index = int(r.next_key_frame_index)
        return m

