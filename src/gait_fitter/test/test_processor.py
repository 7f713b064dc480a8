"""FitterProcessor: the message-level stage the live node and the offline pipeline share."""

from __future__ import annotations

from gait_common.msgconv import set_stamp
from gait_fitter.processor import FitterProcessor
from gait_msgs.msg import GaitCycle


def _cycle(i: int, stamp: int) -> GaitCycle:
    m = GaitCycle()
    set_stamp(m.header.stamp, stamp)
    m.frame_index = i
    m.status = 'ok'
    return m


def test_a_frame_whose_mask_was_dropped_at_the_cap_is_shed_not_no_mask():
    """Under overload the node refuses masks at its queue cap; that frame's status says shed and why, and a
    frame whose mask simply never came still says no_mask."""
    p = FitterProcessor()
    p.note_dropped_mask(1_000_000_000)
    out = p.on_cycle(_cycle(0, 1_000_000_000))
    out.extend(p.on_cycle(_cycle(1, 1_040_000_000)))
    out.extend(p.flush_masks())
    out.extend(p.flush())
    by_index = {s.frame_index: s for s in out.statuses}
    assert sorted(by_index) == [0, 1]
    assert by_index[0].reason == 'shed' and 'queue cap' in by_index[0].detail
    assert by_index[1].reason == 'no_mask'
    assert not p._dropped_masks  # used once, then forgotten


def test_the_dropped_mask_memory_is_bounded():
    p = FitterProcessor()
    for k in range(1500):
        p.note_dropped_mask(k)
    assert len(p._dropped_masks) == 1000 and 1499 in p._dropped_masks and 0 not in p._dropped_masks
