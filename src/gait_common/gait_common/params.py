"""Node-level parameters (besides the algorithm config classes): one spec each, shared by nodes, `process` and docs."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gait_common.validate import Range, check_value

#: (0, inf): a positive finite number.
POSITIVE = Range(0, None, lo_open=True)
#: [0, inf): a non-negative finite number.
NON_NEGATIVE = Range(0, None)


@dataclass(frozen=True)
class ParamSpec:
    """One node-level parameter: its type is that of ``default``; ``range`` / ``choices`` limit its value.

    ``extra_check(value)`` (optional) raises ConfigError for a rule that a range cannot express.
    """

    name: str
    default: Any
    description: str
    extra_check: Callable[[Any], None] | None = None
    range: Range | None = field(default=None, kw_only=True)
    choices: tuple[str, ...] | None = field(default=None, kw_only=True)

    @property
    def value_type(self) -> type:
        return type(self.default)

    def check(self, v: Any) -> Any:
        """``v`` checked (type, range, choices, extra check) and as stored (an int for a float parameter: float)."""
        v = check_value(self.name, v, self.value_type, rng=self.range, choices=self.choices)
        if self.extra_check is not None:
            self.extra_check(v)
        return v

    def value(self, params: dict) -> Any:
        """This parameter from a flat dict (YAML), checked; the default when absent."""
        return self.check(params.get(self.name, self.default))


INPUT_QOS = ParamSpec('input_qos', 'sensor_data',
                      "camera/mask input QoS: 'sensor_data' (best effort, matches any camera driver) or 'reliable'",
                      choices=('sensor_data', 'reliable'))
SYNC_WINDOW = ParamSpec('sync_window_s', 0.1,
                        'a frame whose mask has not come once a mask this much newer (s) arrived is taken as maskless',
                        range=NON_NEGATIVE)
MASK_TIMEOUT = ParamSpec('mask_timeout_s', 0.5, 'wall-clock wait (s) for a mask when the mask stream stalls (live only)',
                         range=POSITIVE)
CLOCK_JUMP = ParamSpec('clock_jump_s', 1.0,
                       'a stamp this far (s) behind the previous one restarts the stream (replay loop, sim reset)',
                       range=POSITIVE)
CAMERA_HEIGHT = ParamSpec('camera_height_m', 1.0, 'optical centre above the floor (m)', range=POSITIVE)
CAMERA_PITCH = ParamSpec('camera_pitch_rad', 0.0, 'downward pitch of the optical axis (rad)',
                         range=Range(-math.pi / 2, math.pi / 2, lo_open=True, hi_open=True))
IDLE_FLUSH = ParamSpec('idle_flush_s', 2.0,
                       'after this long (s) without input the stream is taken as ended: held frames are released',
                       range=POSITIVE)
PUBLISH_MODEL_MASK = ParamSpec('publish_model_mask', True, 'publish the projected model silhouette on gait/model_mask')
PUBLISH_MARKERS = ParamSpec('publish_markers', False,
                            'publish the superquadric body as a MarkerArray on gait/body_markers (costs CPU)')

MAX_BACKLOG = ParamSpec('max_backlog_frames', 30,
                        'frames waiting beyond this are shed (status shed, counted); the worker queue holds at most '
                        'max(4 x this, 120) messages, beyond that new frames are shed at once and masks dropped '
                        '(counted)',
                        range=Range(1, None))

TRACKER_PARAMS = (INPUT_QOS, SYNC_WINDOW, MASK_TIMEOUT, CLOCK_JUMP, MAX_BACKLOG)
KEYFRAMES_PARAMS = (INPUT_QOS, SYNC_WINDOW, MASK_TIMEOUT, IDLE_FLUSH, CLOCK_JUMP, CAMERA_HEIGHT, CAMERA_PITCH,
                    MAX_BACKLOG)
FITTER_PARAMS = (INPUT_QOS, SYNC_WINDOW, MASK_TIMEOUT, IDLE_FLUSH, CLOCK_JUMP, CAMERA_HEIGHT, CAMERA_PITCH,
                 PUBLISH_MODEL_MASK, PUBLISH_MARKERS, MAX_BACKLOG)
