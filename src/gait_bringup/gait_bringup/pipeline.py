"""The three stages in one process, fed message by message: the offline twin of the live node chain."""

from __future__ import annotations

import difflib
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from gait_common import names
from gait_common.config import config_from_params, param_names
from gait_common.errors import ConfigError
from gait_common.params import (
    CAMERA_HEIGHT,
    CAMERA_PITCH,
    CLOCK_JUMP,
    FITTER_PARAMS,
    KEYFRAMES_PARAMS,
    PUBLISH_MARKERS,
    PUBLISH_MODEL_MASK,
    SYNC_WINDOW,
    TRACKER_PARAMS,
)
from gait_common.streamcheck import StampCheckConfig
from gait_common.sync import SyncConfig
from gait_common.validate import check_keys
from gait_fitter.fitting import FitterConfig
from gait_fitter.processor import FitterProcessor
from gait_keyframes.events import EventConfig
from gait_keyframes.footprints import FootprintConfig
from gait_keyframes.processor import KeyframeProcessor
from gait_keyframes.support import SupportConfig
from gait_tracker.processor import TrackerProcessor
from gait_tracker.tracking import TrackerConfig

#: Node names as in config/gait.yaml.
NODE_TRACKER, NODE_KEYFRAMES, NODE_FITTER = 'gait_tracker', 'gait_keyframes', 'gait_fitter'
#: Per node: its node-level parameters, and its config classes with their parameter prefixes.
NODE_PARAMS = {
    NODE_TRACKER: (TRACKER_PARAMS, ((TrackerConfig, ''),)),
    NODE_KEYFRAMES: (KEYFRAMES_PARAMS,
                     ((EventConfig, 'events.'), (FootprintConfig, 'footprints.'), (SupportConfig, 'support.'))),
    NODE_FITTER: (FITTER_PARAMS, ((FitterConfig, ''),)),
}


def node_param_names(node: str) -> list[str]:
    """Every parameter ``node`` (one of :data:`NODE_PARAMS`) declares."""
    specs, configs = NODE_PARAMS[node]
    return [s.name for s in specs] + [n for cls, prefix in configs for n in param_names(cls, prefix)]


def _spec_names(node: str) -> set[str]:
    return {s.name for s in NODE_PARAMS[node][0]}


def check_node_params(params: dict[str, dict], *, source: str) -> None:
    """Refuse a parameter that a gait node does not have (a typo would otherwise be ignored), naming the nearest.

    Sections of other nodes are allowed (one file may configure a whole launch), but a section whose name is
    close to a gait node's is taken for a misspelling of it and refused.
    """
    for name in params:
        if name not in NODE_PARAMS:
            near = difflib.get_close_matches(name, list(NODE_PARAMS), n=1, cutoff=0.8)
            if near:
                msg = f"unknown node '{name}' in {source}: did you mean '{near[0]}'?"
                raise ConfigError(msg)
    for node in NODE_PARAMS:
        check_keys(node_param_names(node), params.get(node, {}), where=f'{source} ({node})')


def default_params_file() -> Path:
    """config/gait.yaml of gait_bringup (installed share, else the source tree)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory('gait_bringup')) / 'config' / 'gait.yaml'
        if p.is_file():
            return p
    except Exception:  # noqa: BLE001 - not installed: use the source tree
        pass
    return Path(__file__).resolve().parents[1] / 'config' / 'gait.yaml'


def load_params(path: str | Path | None = None) -> dict[str, dict]:
    """``{node_name: {param: value}}`` from a ROS 2 parameters YAML file."""
    p = Path(path) if path else default_params_file()
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        msg = f'cannot read parameters file {p}: {err}'
        raise ConfigError(msg) from None
    if not isinstance(data, dict):
        msg = f'parameters file {p} must hold a mapping of node names to ros__parameters, not {type(data).__name__}'
        raise ConfigError(msg)
    out = {}
    for node, body in data.items():
        params = (body or {}).get('ros__parameters', {}) if isinstance(body, dict) else {}
        out[node.lstrip('/')] = _flatten(params)
    check_node_params(out, source=p.name)
    return out


def _flatten(d: dict, prefix: str = '') -> dict:
    flat = {}
    for k, v in d.items():
        if isinstance(v, dict):
            flat.update(_flatten(v, f'{prefix}{k}.'))
        else:
            flat[f'{prefix}{k}'] = v
    return flat


def _common(p: dict) -> tuple[SyncConfig, StampCheckConfig]:
    return (SyncConfig(window_ns=int(SYNC_WINDOW.value(p) * 1e9)),
            StampCheckConfig(clock_jump_ns=int(CLOCK_JUMP.value(p) * 1e9)))


@dataclass
class StageTimes:
    """CPU time spent in each stage (s)."""

    tracker: float = 0.0
    keyframes: float = 0.0
    fitter: float = 0.0


@dataclass
class Pipeline:
    """Tracker -> keyframes -> fitter, with the node's parameters, in one process and deterministic."""

    params: dict[str, dict] = field(default_factory=load_params)

    def __post_init__(self) -> None:
        pt = self.params.get(NODE_TRACKER, {})
        pk = self.params.get(NODE_KEYFRAMES, {})
        pf = self.params.get(NODE_FITTER, {})
        check_node_params(self.params, source='parameters')
        sync, stamps = _common(pt)
        self.tracker = TrackerProcessor(config_from_params(TrackerConfig, pt, others=_spec_names(NODE_TRACKER)), sync=sync, stamps=stamps)
        sync, stamps = _common(pk)
        self.keyframes = KeyframeProcessor(
            config_from_params(EventConfig, pk, prefix='events.'),
            config_from_params(FootprintConfig, pk, prefix='footprints.'), sync=sync, stamps=stamps,
            camera_height_m=CAMERA_HEIGHT.value(pk), camera_pitch_rad=CAMERA_PITCH.value(pk),
            support=config_from_params(SupportConfig, pk, prefix='support.'))
        sync, stamps = _common(pf)
        self.fitter = FitterProcessor(
            config_from_params(FitterConfig, pf, others=_spec_names(NODE_FITTER)), sync=sync, stamps=stamps,
            camera_height_m=CAMERA_HEIGHT.value(pf), camera_pitch_rad=CAMERA_PITCH.value(pf),
            publish_model_mask=PUBLISH_MODEL_MASK.value(pf), publish_markers=PUBLISH_MARKERS.value(pf))
        self.times = StageTimes()

    def on_image(self, msg) -> list[tuple[str, object]]:
        t0 = time.process_time()
        tracks = self.tracker.on_image(msg)
        self.times.tracker += time.process_time() - t0
        return self._after_tracker(tracks)

    def on_mask(self, msg) -> list[tuple[str, object]]:
        # Downstream stages see the mask first, as in the live graph where it reaches them directly.
        out = []
        t0 = time.process_time()
        out += self._fitter_out(self.fitter.on_mask(msg))
        t1 = time.process_time()
        out += self._after_keyframes(self.keyframes.on_mask(msg))
        t2 = time.process_time()
        self.times.fitter += t1 - t0
        self.times.keyframes += t2 - t1
        t0 = time.process_time()
        tracks = self.tracker.on_mask(msg)
        self.times.tracker += time.process_time() - t0
        return out + self._after_tracker(tracks)

    def on_camera_info(self, msg) -> list[tuple[str, object]]:
        self.keyframes.on_camera_info(msg)
        self.fitter.on_camera_info(msg)
        return []

    def robot_description(self):
        """std_msgs/String with the URDF of the currently fitted body."""
        from std_msgs.msg import String

        return String(data=self.fitter.robot_description())

    def fitter_renders(self) -> tuple[int, int, int]:
        """``(all renders, renders of the fitted frames themselves, frames fitted)`` of the fitter since its last
        reset (key-frame mode; the difference of the first two is what the key-frame searches cost)."""
        st = self.fitter.fitter.stats
        return st['renders'], st['frame_renders'], st['frames_fitted']

    def finish(self) -> list[tuple[str, object]]:
        """End of input: release everything still waiting, stage by stage."""
        t0 = time.process_time()
        tracks = self.tracker.flush()
        self.times.tracker += time.process_time() - t0
        out = self._after_tracker(tracks)
        t0 = time.process_time()
        kout = self.keyframes.flush()
        self.times.keyframes += time.process_time() - t0
        out += self._after_keyframes(kout)
        t0 = time.process_time()
        fout = self.fitter.flush()  # offline (release 'end') most of the fitting happens here
        self.times.fitter += time.process_time() - t0
        return out + self._fitter_out(fout)

    # -- cascade -----------------------------------------------------------------------------------
    def _after_tracker(self, tracks) -> list[tuple[str, object]]:
        out: list[tuple[str, object]] = []
        for t in tracks:
            out.append((names.TOPIC_TRACKS, t))
            t0 = time.process_time()
            kout = self.keyframes.on_tracks(t)
            self.times.keyframes += time.process_time() - t0
            out += self._after_keyframes(kout)
        return out

    def _after_keyframes(self, kout) -> list[tuple[str, object]]:
        out: list[tuple[str, object]] = [(names.TOPIC_KEY_FRAMES, m) for m in kout.key_frames]
        out += [(names.TOPIC_FOOTPRINTS, m) for m in kout.footprints]
        for c in kout.cycles:
            out.append((names.TOPIC_CYCLE, c))
            t0 = time.process_time()
            fout = self.fitter.on_cycle(c)
            self.times.fitter += time.process_time() - t0
            out += self._fitter_out(fout)
        return out

    @staticmethod
    def _fitter_out(fout) -> list[tuple[str, object]]:
        from std_msgs.msg import String

        out: list[tuple[str, object]] = [(names.TOPIC_JOINT_STATES, m) for m in fout.joint_states]
        out += [(names.TOPIC_MODEL_MASK, m) for m in fout.model_masks]
        out += [(names.TOPIC_STATUS, m) for m in fout.statuses]
        out += [(names.TOPIC_MARKERS, m) for m in fout.markers]
        if fout.robot_description is not None:
            out.append((names.TOPIC_ROBOT_DESCRIPTION, String(data=fout.robot_description)))
        return out
