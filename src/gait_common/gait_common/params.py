"""Node-level parameters (besides the algorithm config classes): one spec each, shared by nodes, `process` and docs."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gait_common.errors import ConfigError


def positive(name: str, *, allow_zero: bool = False) -> Callable[[Any], None]:
    """A check: a finite number > 0 (or >= 0)."""
    def check(v) -> None:
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) \
            and (v >= 0 if allow_zero else v > 0)
        if not ok:
            msg = f'{name} must be a finite number {">=" if allow_zero else ">"} 0, got {v!r}'
            raise ConfigError(msg)
    return check


def one_of(name: str, choices: tuple[str, ...]) -> Callable[[Any], None]:
    def check(v) -> None:
        if v not in choices:
            msg = f'{name} must be one of {", ".join(choices)}, got {v!r}'
            raise ConfigError(msg)
    return check


def angle(name: str) -> Callable[[Any], None]:
    def check(v) -> None:
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) < math.pi / 2):
            msg = f'{name} must be a number in (-pi/2, pi/2) rad, got {v!r}'
            raise ConfigError(msg)
    return check


def boolean(name: str) -> Callable[[Any], None]:
    def check(v) -> None:
        if not isinstance(v, bool):
            msg = f'{name} must be true or false, got {v!r}'
            raise ConfigError(msg)
    return check


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    check: Callable[[Any], None]

    def value(self, params: dict) -> Any:
        """This parameter from a flat dict (YAML), checked; the default when absent."""
        v = params.get(self.name, self.default)
        if isinstance(self.default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        self.check(v)
        return v


INPUT_QOS = ParamSpec('input_qos', 'sensor_data',
                      "camera/mask input QoS: 'sensor_data' (best effort, matches any camera driver) or 'reliable'",
                      one_of('input_qos', ('sensor_data', 'reliable')))
SYNC_WINDOW = ParamSpec('sync_window_s', 0.1,
                        'a frame whose mask has not come once a mask this much newer (s) arrived is taken as maskless',
                        positive('sync_window_s', allow_zero=True))
MASK_TIMEOUT = ParamSpec('mask_timeout_s', 0.5, 'wall-clock wait (s) for a mask when the mask stream stalls (live only)',
                         positive('mask_timeout_s'))
CLOCK_JUMP = ParamSpec('clock_jump_s', 1.0,
                       'a stamp this far (s) behind the previous one restarts the stream (replay loop, sim reset)',
                       positive('clock_jump_s'))
CAMERA_HEIGHT = ParamSpec('camera_height_m', 1.0, 'optical centre above the floor (m)', positive('camera_height_m'))
CAMERA_PITCH = ParamSpec('camera_pitch_rad', 0.0, 'downward pitch of the optical axis (rad)', angle('camera_pitch_rad'))
IDLE_FLUSH = ParamSpec('idle_flush_s', 2.0,
                       'after this long (s) without input the stream is taken as ended: held frames are released',
                       positive('idle_flush_s'))
PUBLISH_MODEL_MASK = ParamSpec('publish_model_mask', True, 'publish the projected model silhouette on gait/model_mask',
                               boolean('publish_model_mask'))
PUBLISH_MARKERS = ParamSpec('publish_markers', False,
                            'publish the superquadric body as a MarkerArray on gait/body_markers (costs CPU)',
                            boolean('publish_markers'))

MAX_BACKLOG = ParamSpec('max_backlog_frames', 30,
                        'frames waiting beyond this are shed (status shed, counted); the worker queue holds at most '
                        'max(4 x this, 120) messages, beyond that new frames are shed at once and masks dropped '
                        '(counted)',
                        positive('max_backlog_frames'))

TRACKER_PARAMS = (INPUT_QOS, SYNC_WINDOW, MASK_TIMEOUT, CLOCK_JUMP, MAX_BACKLOG)
KEYFRAMES_PARAMS = (INPUT_QOS, SYNC_WINDOW, MASK_TIMEOUT, IDLE_FLUSH, CLOCK_JUMP, CAMERA_HEIGHT, CAMERA_PITCH,
                    MAX_BACKLOG)
FITTER_PARAMS = (INPUT_QOS, SYNC_WINDOW, MASK_TIMEOUT, IDLE_FLUSH, CLOCK_JUMP, CAMERA_HEIGHT, CAMERA_PITCH,
                 PUBLISH_MODEL_MASK, PUBLISH_MARKERS, MAX_BACKLOG)
