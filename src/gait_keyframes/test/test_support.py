import numpy as np
import pytest

from gait_common.errors import ConfigError
from gait_keyframes.events import GaitEvent
from gait_keyframes.support import DoubleSupportRefiner, SupportConfig, foot_spread


def walker(spread: int, h=100, w=200):
    m = np.zeros((h, w), bool)
    m[10:80, 95:105] = True  # body
    m[80:100, 100 - spread // 2:100 - spread // 2 + 6] = True  # rear foot
    m[80:100, 100 + spread // 2 - 6:100 + spread // 2] = True  # front foot
    return m


def test_foot_spread_measures_the_feet_region():
    assert foot_spread(walker(60)) == 60
    assert foot_spread(walker(20)) == 20
    assert np.isnan(foot_spread(np.zeros((10, 10), bool)))


def test_refine_moves_the_valley_to_the_widest_feet():
    r = DoubleSupportRefiner(SupportConfig(window_frames=3))
    spreads = [20, 30, 44, 60, 52, 40, 30, 20]
    for f, s in enumerate(spreads):
        r.add(f, 1000 + f, walker(s))
    ev = GaitEvent('key_frame', 5, 1005, 3.0, 17)
    out = r.refine(ev)
    assert (out.frame_index, out.stamp_ns, out.confirmed_frame_index) == (3, 1003, 17)


def test_refine_keeps_the_valley_without_silhouettes_or_when_off():
    r = DoubleSupportRefiner()
    for f in range(8):
        r.add(f, f, None)
    ev = GaitEvent('key_frame', 5, 5, 0.0, 17)
    assert r.refine(ev) == ev
    off = DoubleSupportRefiner(SupportConfig(window_frames=0))
    off.add(4, 4, walker(80))
    assert off.refine(ev) == ev


def test_history_is_bounded_and_config_checked():
    r = DoubleSupportRefiner(SupportConfig(history_frames=10))
    for f in range(100):
        r.add(f, f, walker(30))
    assert len(r._hist) == 10
    with pytest.raises(ConfigError, match='window_frames'):
        SupportConfig(window_frames=-1)
    with pytest.raises(ConfigError, match='foot_region_fraction'):
        SupportConfig(foot_region_fraction=0.0)


def test_spread_events_stand_for_the_trajectory_only_where_the_feet_move():
    """A walking feet spread covers its frames; a still one, noise alone, or no silhouette does not."""
    rng = np.random.default_rng(0)
    walking, still, none = DoubleSupportRefiner(), DoubleSupportRefiner(), DoubleSupportRefiner()
    for f in range(60):
        walking.add(f, f, walker(round(40 + 30 * np.cos(2 * np.pi * f / 16))))
        still.add(f, f, walker(40 + 2 * int(rng.integers(-1, 2))))
        none.add(f, f, None)
    assert walking.covers(40) and not walking.covers(80)
    assert not still.covers(40)
    assert not none.covers(40)
    off = DoubleSupportRefiner(SupportConfig(detect_events=False))
    for f in range(60):
        assert off.add(f, f, walker(round(40 + 30 * np.cos(2 * np.pi * f / 16)))) == []
    assert not off.covers(40)


def test_feet_spread_events_are_its_maxima_and_minima():
    r = DoubleSupportRefiner()
    events = []
    for f in range(80):
        events += r.add(f, 1000 + f, walker(round(40 + 30 * np.cos(2 * np.pi * (f - 4) / 16))))
    events += r.flush()
    keys = [e.frame_index for e in events if e.kind == 'key_frame']
    mids = [e.frame_index for e in events if e.kind == 'peak']
    assert keys and mids
    assert all(min((k - 4) % 16, 16 - (k - 4) % 16) <= 1 for k in keys), keys
    assert all(min((m - 12) % 16, 16 - (m - 12) % 16) <= 1 for m in mids), mids
    assert len(keys) >= 4 and len(mids) >= 4
