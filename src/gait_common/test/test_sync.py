import pytest

from gait_common.errors import ConfigError
from gait_common.sync import StampSync, SyncConfig

MS = 1_000_000


def test_mask_after_image_pairs():
    s = StampSync()
    assert s.add_primary(10 * MS, 'a') == []
    assert s.add_mask(10 * MS, 'ma') == [(10 * MS, 'a', 'ma')]


def test_mask_before_image_pairs():
    s = StampSync()
    assert s.add_mask(10 * MS, 'ma') == []
    assert s.add_primary(10 * MS, 'a') == [(10 * MS, 'a', 'ma')]


def test_missing_mask_released_when_newer_mask_passes_window():
    s = StampSync(SyncConfig(window_ns=50 * MS))
    s.add_primary(0, 'a')
    assert s.add_mask(40 * MS, 'late') == []  # within the window: 'a' may still get its mask
    s.add_primary(40 * MS, 'b')
    out = s.add_mask(60 * MS, 'm60')
    assert out == [(0, 'a', None), (40 * MS, 'b', 'late')]


def test_order_is_kept_when_a_later_frame_is_complete_first():
    s = StampSync()
    s.add_primary(0, 'a')
    s.add_primary(33 * MS, 'b')
    assert s.add_mask(33 * MS, 'mb') == []  # 'a' still waits
    assert s.add_mask(0, 'ma') == [(0, 'a', 'ma'), (33 * MS, 'b', 'mb')]


def test_stalled_masks_release_after_max_pending():
    s = StampSync(SyncConfig(max_pending=3))
    out = []
    for i in range(5):
        out += s.add_primary(i * 33 * MS, i)
    assert [o[1] for o in out] == [0, 1]
    assert all(o[2] is None for o in out)


def test_flush_releases_everything_in_order():
    s = StampSync()
    s.add_primary(0, 'a')
    s.add_primary(1, 'b')
    s.add_mask(1, 'mb')
    assert s.flush() == [(0, 'a', None), (1, 'b', 'mb')]
    assert s.pending == 0


def test_mask_buffer_is_bounded():
    s = StampSync(SyncConfig(max_masks=5))
    for i in range(50):
        s.add_mask(i, i)
    assert len(s._masks) <= 5
    assert s.unmatched_masks == 45


def test_invalid_config():
    with pytest.raises(ConfigError, match='window'):
        SyncConfig(window_ns=-1)
    with pytest.raises(ConfigError, match='max_pending'):
        SyncConfig(max_pending=0)
