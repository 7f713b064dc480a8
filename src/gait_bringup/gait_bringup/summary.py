"""Counting what a run produced: the summary that `process` and `demo` print."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gait_common import names

if TYPE_CHECKING:
    from gait_bringup.pipeline import StageTimes


@dataclass
class RunSummary:
    """Counts over the output topics of one run."""

    frames_in: int = 0
    joint_states: int = 0
    key_frames: int = 0
    footprints: int = 0
    statuses: int = 0
    rqi_sum: float = 0.0
    rqi_n: int = 0
    outcomes: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0
    cadence: float = math.nan
    #: Ctrl-C stopped the reading: the outputs cover the frames read until then.
    interrupted: bool = False
    #: CPU time of each stage (s) when they ran in this process (`process`); None when they ran elsewhere.
    stage_cpu_s: StageTimes | None = None
    #: The fitter's renders (all, of the fitted frames, frames fitted) when it ran in this process; else None.
    fitter_renders: tuple[int, int, int] | None = None

    def add(self, topic: str, msg) -> None:
        topic = topic.lstrip('/')
        if topic == names.TOPIC_JOINT_STATES:
            self.joint_states += 1
        elif topic == names.TOPIC_KEY_FRAMES:
            self.key_frames += 1
        elif topic == names.TOPIC_FOOTPRINTS:
            self.footprints += 1
        elif topic == names.TOPIC_CYCLE:
            if math.isfinite(msg.cadence_steps_per_min):
                self.cadence = float(msg.cadence_steps_per_min)
        elif topic == names.TOPIC_STATUS:
            self.statuses += 1
            key = 'fitted' if msg.outcome == 0 else f'skipped:{msg.reason}'
            if msg.outcome == 0 and msg.reason != 'none':
                key = f'fitted:{msg.reason}'
            self.outcomes[key] = self.outcomes.get(key, 0) + 1
            if msg.outcome == 0 and math.isfinite(msg.rqi):
                self.rqi_sum += float(msg.rqi)
                self.rqi_n += 1

    @property
    def unaccounted(self) -> int:
        """Input frames without exactly one status."""
        return self.frames_in - self.statuses

    def lines(self) -> list[str]:
        fps = self.frames_in / self.wall_s if self.wall_s > 0 else math.nan
        mean_rqi = self.rqi_sum / self.rqi_n if self.rqi_n else math.nan
        outcomes = ', '.join(f'{k} {v}' for k, v in sorted(self.outcomes.items())) or 'none'
        return [
            f'frames in:        {self.frames_in}',
            f'JointStates out:  {self.joint_states}',
            f'key frames:       {self.key_frames}',
            f'footprints:       {self.footprints}',
            f'mean RQI:         {mean_rqi:.3f}',
            f'cadence:          {self.cadence:.1f} steps/min',
            f'throughput:       {fps:.1f} frames/s ({self.wall_s:.2f} s)',
            f'outcomes:         {outcomes}',
            f'unaccounted:      {self.unaccounted}',
        ]
