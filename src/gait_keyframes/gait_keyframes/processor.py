"""Message-level key-frame stage: Tracks + masks in; GaitCycle per frame, KeyFrame and Footprint events out.

Events come from two online detectors with the same lag: the head/shoulder trajectory's (``events.py``) and
the masks' feet spread's (``support.py``); the feet spread decides wherever silhouettes show it moving.

No rclpy graph: the live node and the offline pipeline drive this same object.
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import Point

from gait_common.errors import ConfigError, ImageError
from gait_common.msgconv import camera_from_info, mask_msg_to_bool, set_stamp, stamp_to_ns
from gait_common.streamcheck import CLOCK_JUMP, OK, FrameClock, StampCheck, StampCheckConfig
from gait_common.sync import StampSync, SyncConfig
from gait_keyframes.events import KEY_FRAME, PEAK, EventConfig, GaitEvent, GaitEventDetector
from gait_keyframes.footprints import Footprint, FootprintConfig, FootprintDetector
from gait_keyframes.support import DoubleSupportRefiner, SupportConfig
from gait_msgs.msg import Footprint as FootprintMsg
from gait_msgs.msg import GaitCycle, KeyFrame

#: How many recent events each GaitCycle carries.
HISTORY = 8
#: An event of one kind (key frame or peak) sooner than this fraction of the median half period of the
#: published key frames after the last one of its kind is not published: steps vary by far less than that.
MIN_STEP_FRACTION = 0.6


@dataclass
class KeyframeCounters:
    frames: int = 0
    key_frames: int = 0
    peaks: int = 0
    footprints: int = 0
    resets: int = 0
    by_status: dict[str, int] = field(default_factory=dict)


@dataclass
class KeyframeOutputs:
    """What one call produced, in publication order."""

    cycles: list[GaitCycle] = field(default_factory=list)
    key_frames: list[KeyFrame] = field(default_factory=list)
    footprints: list[FootprintMsg] = field(default_factory=list)

    def extend(self, other: KeyframeOutputs) -> None:
        self.key_frames += other.key_frames
        self.footprints += other.footprints
        self.cycles += other.cycles


class KeyframeProcessor:
    """Key frames, mid-stance peaks and footprints from the tracker's trajectory and the masks."""

    def __init__(self, events: EventConfig | None = None, footprints: FootprintConfig | None = None, *,
                 sync: SyncConfig | None = None, stamps: StampCheckConfig | None = None,
                 camera_height_m: float = 1.0, camera_pitch_rad: float = 0.0,
                 support: SupportConfig | None = None) -> None:
        self.event_config = events or EventConfig()
        self.support = DoubleSupportRefiner(support, self.event_config)
        self.footprint_config = footprints or FootprintConfig()
        self.events = GaitEventDetector(self.event_config)
        self.feet = FootprintDetector(self.footprint_config)
        self.sync = StampSync(sync)
        self.stamps = StampCheck(stamps)
        self.camera_height_m = camera_height_m
        self.camera_pitch_rad = camera_pitch_rad
        self.camera = None
        self.camera_error = ''
        self.counters = KeyframeCounters()
        self._key_frames: deque[KeyFrame] = deque(maxlen=HISTORY)
        self._footprints: deque[FootprintMsg] = deque(maxlen=HISTORY)
        self._peaks: deque[tuple[int, int]] = deque(maxlen=HISTORY)
        self.last_reset_reason = ''
        self._last_frame_id = ''
        # The detectors count frames on the stream's time base (FrameClock), so a dropped frame is a
        # gap to them; messages use Tracks.frame_index. This maps one to the other (bounded).
        self.clock = FrameClock()
        self._frames: OrderedDict[int, int] = OrderedDict()
        # Detector frame of the last key frame / peak published (the two event sources are merged).
        self._last_emitted: dict[str, int] = {}
        self._last_emitted_ns: dict[str, int] = {}

    @property
    def pending(self) -> int:
        """Tracks waiting for their mask."""
        return self.sync.pending

    def reconfigure(self, events: EventConfig | None = None, footprints: FootprintConfig | None = None,
                    support: SupportConfig | None = None) -> None:
        """Detect with the given configs from now on (None keeps that part's current config).

        Event detection restarts: candidates not yet confirmed, the frame clock, the support history,
        the footprint detector and the recent events that GaitCycle carries are those of the old
        parameters and are forgotten. Tracks already waiting for their mask stay and get their GaitCycle
        (under the new parameters) when it comes; the stamp check and the counters carry on.
        """
        if events is not None:
            self.event_config = events
        if footprints is not None:
            self.footprint_config = footprints
        self.events = GaitEventDetector(self.event_config)
        self.support = DoubleSupportRefiner(support or self.support.config, self.event_config)
        self._restart_detection()

    def reset(self, *, keep_masks_near_ns: int | None = None) -> None:
        """Forget the stream (a clock jump); masks near ``keep_masks_near_ns`` stay."""
        self.sync.reset(keep_near_ns=keep_masks_near_ns, span_ns=self.stamps.config.clock_jump_ns)
        self._restart_detection()

    def _restart_detection(self) -> None:
        self.events.reset()
        self.support.reset()
        self.clock.reset()
        self._frames.clear()
        self.feet = FootprintDetector(self.footprint_config)
        self._key_frames.clear()
        self._footprints.clear()
        self._peaks.clear()
        self._last_emitted.clear()
        self._last_emitted_ns.clear()

    def on_camera_info(self, msg) -> None:
        try:
            self.camera = camera_from_info(msg, height_m=self.camera_height_m, pitch_rad=self.camera_pitch_rad)
            self.camera_error = ''
        except ConfigError as err:
            self.camera, self.camera_error = None, f'camera_info ignored: {err}'

    def on_tracks(self, msg, *, shed: bool = False) -> KeyframeOutputs:
        """Accept one Tracks; returns what is released now (the GaitCycle of this or earlier frames).

        ``shed=True`` (the node is overloaded) is the light path: the frame still gets its GaitCycle, with
        status ``shed``, so the fitter reports it; its trajectory point (if it has one) still feeds the
        event detector, which is cheap, but its mask is not used (no support refinement, no static foot
        points), which is where the cost is.
        """
        if shed and msg.status == 'ok':
            msg.status = 'shed'
            msg.detail = 'dropped under overload: the keyframes node was behind by more than max_backlog_frames'
        out = KeyframeOutputs()
        stamp = stamp_to_ns(msg.header.stamp)
        verdict = self.stamps.check(stamp)
        if verdict == CLOCK_JUMP:
            out.extend(self._release(self.sync.flush()))
            self.reset(keep_masks_near_ns=stamp)
            self.counters.resets += 1
            self.last_reset_reason = f'clock jumped back to {stamp} ns at frame {msg.frame_index}; events reset'
        elif verdict != OK and msg.status == 'ok':
            # The tracker already flags its own stamp problems; this catches a re-stamped Tracks stream.
            msg.status, msg.detail = verdict, 'tracks stamp not after the previous one'
        out.extend(self._release(self.sync.add_primary(stamp, msg)))
        return out

    def on_mask(self, msg) -> KeyframeOutputs:
        return self._release(self.sync.add_mask(stamp_to_ns(msg.header.stamp), msg))

    def flush_masks(self) -> KeyframeOutputs:
        """Release tracks waiting for a mask that did not come (live mask timeout)."""
        return self._release(self.sync.flush())

    def flush(self) -> KeyframeOutputs:
        """End of the stream: release everything and decide the events the lag still held back."""
        out = self._release(self.sync.flush())
        frame_id = self._last_frame_id
        for ev in self._merge(self.events.flush(), self.support.flush()):
            if ev.kind == KEY_FRAME:
                out.key_frames.append(self._key_frame_msg(ev, frame_id))
                self.counters.key_frames += 1
            elif ev.kind == PEAK:
                self._peaks.append((self._frame(ev.frame_index), ev.stamp_ns))
                self.counters.peaks += 1
                for fp in self.feet.add_peak(ev) or []:
                    out.footprints.append(self._footprint_msg(fp, frame_id))
                    self.counters.footprints += 1
        return out

    # -- internals ---------------------------------------------------------------------------------
    def _release(self, released) -> KeyframeOutputs:
        out = KeyframeOutputs()
        for _, tracks, mask_msg in released:
            self._process(tracks, mask_msg, out)
        return out

    def _process(self, tracks, mask_msg, out: KeyframeOutputs) -> None:
        self._last_frame_id = tracks.header.frame_id
        stamp = stamp_to_ns(tracks.header.stamp)
        self.counters.frames += 1
        stamp_problem = tracks.status in ('duplicate_stamp', 'out_of_order')
        index = -1
        if not stamp_problem:
            index = self.clock.index(stamp)
            self._frames[index] = int(tracks.frame_index)
            while len(self._frames) > 512:
                self._frames.popitem(last=False)
        y = float(tracks.trajectory_y) if (tracks.has_trajectory and not stamp_problem) else math.nan
        traj_events: list[GaitEvent] = [] if stamp_problem else self.events.step(index, stamp, y)

        mask = None
        if mask_msg is not None and tracks.status == 'ok':
            try:
                mask = mask_msg_to_bool(mask_msg)
            except ImageError:
                mask = None
        spread_events = [] if stamp_problem else self.support.add(index, stamp, mask)
        events = self._merge(traj_events, spread_events)
        H = np.asarray(tracks.homography, dtype=float).reshape(3, 3)
        new_feet: list[Footprint] = [] if stamp_problem else list(self.feet.step(index, stamp, mask, H))

        for ev in events:
            if ev.kind == KEY_FRAME:
                out.key_frames.append(self._key_frame_msg(ev, tracks.header.frame_id))
                self.counters.key_frames += 1
            elif ev.kind == PEAK:
                self._peaks.append((self._frame(ev.frame_index), ev.stamp_ns))
                self.counters.peaks += 1
                new_feet += list(self.feet.add_peak(ev) or [])
        for fp in new_feet:
            out.footprints.append(self._footprint_msg(fp, tracks.header.frame_id))
            self.counters.footprints += 1
        out.cycles.append(self._cycle_msg(tracks, y))
        self.counters.by_status[tracks.status] = self.counters.by_status.get(tracks.status, 0) + 1

    def _merge(self, trajectory: list[GaitEvent], spread: list[GaitEvent]) -> list[GaitEvent]:
        """The events to publish, in frame order, from the trajectory's and the feet spread's detectors.

        Where silhouettes exist and the feet spread moves, the feet-spread events are the key frames and
        peaks; a trajectory event is kept only elsewhere (``DoubleSupportRefiner.covers``). Key frames are
        refined to the widest feet. Two events of one kind closer than ``min_separation_frames`` are never
        both published.
        """
        events = [e for e in trajectory if not self.support.covers(e.frame_index)] + list(spread)
        # (a feet-spread key frame moves to the widest-feet frame itself, as its extremum is smoothed)
        events = [self.support.refine(e) if e.kind == KEY_FRAME else e for e in events]
        out = []
        half = self._half_period_s()
        for ev in sorted(events, key=lambda e: e.frame_index):
            last = self._last_emitted.get(ev.kind)
            if last is not None and abs(ev.frame_index - last) < self.event_config.min_separation_frames:
                continue
            # Two double supports (or two mid-stances) are a step apart: one much sooner than the steps so
            # far is a wobble of the signal (e.g. a feet spread with frames missing), not a step.
            last_ns = self._last_emitted_ns.get(ev.kind)
            if half is not None and last_ns is not None \
                    and abs(ev.stamp_ns - last_ns) < MIN_STEP_FRACTION * half * 1e9:
                continue
            self._last_emitted[ev.kind] = ev.frame_index
            self._last_emitted_ns[ev.kind] = ev.stamp_ns
            out.append(ev)
        return out

    def _half_period_s(self) -> float | None:
        """Median spacing (s) of the recent published key frames; None until two."""
        stamps = np.asarray([stamp_to_ns(k.header.stamp) for k in self._key_frames], dtype=np.int64)
        d = np.diff(stamps).astype(float) * 1e-9
        d = d[d > 0]
        return float(np.median(d)) if d.size else None

    def _frame(self, t: int) -> int:
        """Tracks.frame_index of detector frame ``t`` (the nearest frame that arrived, for a gap)."""
        t = int(t)
        if t in self._frames:
            return self._frames[t]
        if not self._frames:
            return t
        nearest = min(self._frames, key=lambda k: (abs(k - t), k))
        return self._frames[nearest]

    def _key_frame_msg(self, ev: GaitEvent, frame_id: str) -> KeyFrame:
        m = KeyFrame()
        set_stamp(m.header.stamp, ev.stamp_ns)
        m.header.frame_id = frame_id
        m.frame_index = self._frame(ev.frame_index)
        m.confirmed_frame_index = self._frame(ev.confirmed_frame_index)
        m.trajectory_y = float(ev.value)
        prev = self._key_frames[-1] if self._key_frames else None
        m.half_period_s = (ev.stamp_ns - stamp_to_ns(prev.header.stamp)) * 1e-9 if prev else math.nan
        self._key_frames.append(m)
        return m

    def _footprint_msg(self, fp: Footprint, frame_id: str) -> FootprintMsg:
        m = FootprintMsg()
        set_stamp(m.header.stamp, fp.peak_stamp_ns)
        m.header.frame_id = frame_id
        m.peak_frame_index = self._frame(fp.peak_frame_index)
        m.image_point = Point(x=float(fp.image_point[0]), y=float(fp.image_point[1]), z=0.0)
        m.stabilised_point = Point(x=float(fp.stabilised_point[0]), y=float(fp.stabilised_point[1]), z=0.0)
        m.first_frame_index = self._frame(fp.first_frame_index)
        m.last_frame_index = self._frame(fp.last_frame_index)
        m.n_points = int(fp.n_points)
        m.has_floor_position = False
        if self.camera is not None:
            p = self.camera.floor_point(np.asarray(fp.image_point, dtype=float))
            if np.all(np.isfinite(p)):
                m.has_floor_position = True
                m.floor_position = Point(x=float(p[0]), y=float(p[1]), z=0.0)
        prev = self._footprints[-1] if self._footprints else None
        prev2 = self._footprints[-2] if len(self._footprints) > 1 else None
        nan = math.nan
        m.step_length_px = nan
        m.step_length_m = nan
        m.stride_length_m = nan
        if prev is not None:
            m.step_length_px = math.hypot(m.stabilised_point.x - prev.stabilised_point.x,
                                          m.stabilised_point.y - prev.stabilised_point.y)
            if m.has_floor_position and prev.has_floor_position:
                m.step_length_m = _dist(m.floor_position, prev.floor_position)
        if prev2 is not None and m.has_floor_position and prev2.has_floor_position:
            m.stride_length_m = _dist(m.floor_position, prev2.floor_position)
        self._footprints.append(m)
        return m

    def _cycle_msg(self, tracks, y: float) -> GaitCycle:
        m = GaitCycle()
        m.header = tracks.header
        m.frame_index = tracks.frame_index
        m.status = tracks.status
        m.detail = tracks.detail
        m.has_trajectory = not math.isnan(y)
        m.trajectory_y = y
        m.key_frames = list(self._key_frames)
        m.footprints = list(self._footprints)
        m.peak_frame_indices = [p[0] for p in self._peaks]
        m.peak_stamps_ns = [p[1] for p in self._peaks]
        hp = self._half_period_s()
        m.half_period_s = float(hp) if hp else math.nan
        m.cadence_steps_per_min = 60.0 / hp if hp else math.nan
        m.lag_frames = int(self.events.lag_frames + self.support.config.window_frames)
        return m


def _dist(a: Point, b: Point) -> float:
    return math.hypot(a.x - b.x, a.y - b.y)
