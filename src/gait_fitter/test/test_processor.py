"""FitterProcessor: the message-level stage the live node and the offline pipeline share."""

from __future__ import annotations

import dataclasses

import numpy as np
from sensor_msgs.msg import CameraInfo, Image

from gait_common.msgconv import fill_image_msg, set_stamp
from gait_fitter.config import FitterConfig
from gait_fitter.fitdata import FitResult
from gait_fitter.processor import FitterProcessor
from gait_msgs.msg import GaitCycle

T0 = 1_000_000_000
PERIOD = 40_000_000


def _cycle(i: int, stamp: int | None = None) -> GaitCycle:
    m = GaitCycle()
    set_stamp(m.header.stamp, T0 + i * PERIOD if stamp is None else stamp)
    m.frame_index = i
    m.status = 'ok'
    m.half_period_s = float('nan')
    return m


def _mask(i: int) -> Image:
    m = Image()
    set_stamp(m.header.stamp, T0 + i * PERIOD)
    a = np.zeros((120, 160), np.uint8)
    a[20:110, 70:90] = 255
    fill_image_msg(m, a)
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


def test_reconfigure_releases_what_the_old_fitter_held_and_fits_on_with_the_new_config():
    p = FitterProcessor()
    info = CameraInfo(width=160, height=120, k=[200.0, 0.0, 80.0, 0.0, 200.0, 60.0, 0.0, 0.0, 1.0])
    p.on_camera_info(info)
    p.robot_description()  # the node latches the URDF at start-up
    statuses = []
    for i in range(5):  # no key frame yet: the fitter holds them
        statuses += p.on_mask(_mask(i)).statuses + p.on_cycle(_cycle(i)).statuses
    assert statuses == []
    assert p.on_cycle(_cycle(5)).statuses == [] and p.pending == 1  # waits for its mask
    new = FitterConfig(hold_max_frames=2, default_height_m=1.5)
    out = p.reconfigure(new)
    # Every frame the old fitter held gets its status now, once, saying why.
    assert [s.frame_index for s in out.statuses] == [0, 1, 2, 3, 4]
    assert {s.reason for s in out.statuses} == {'no_gait_cycle'}
    assert all('parameters changed' in s.detail for s in out.statuses)
    # The new body's URDF is handed out, and the camera from camera_info survives the restart.
    assert out.robot_description is not None and p.fitter.person_height_m == 1.5
    assert p.config is new and p.fitter.config is new
    assert np.allclose(p.fitter.camera.K, np.reshape(info.k, (3, 3)))
    # The frame that waited for its mask goes to the new fitter, which holds at most 2 frames.
    late = p.on_mask(_mask(5)).statuses
    for i in (6, 7):
        late += p.on_mask(_mask(i)).statuses + p.on_cycle(_cycle(i)).statuses
    assert [s.frame_index for s in late] == [5]
    assert late[0].reason == 'no_gait_cycle' and 'hold_max_frames=2' in late[0].detail
    assert [s.frame_index for s in p.flush().statuses] == [6, 7]
    assert p.counters.frames == 8


def test_every_float_of_a_result_reaches_its_frame_status():
    """Each float field of a FitResult (factors, offsets, trunk lean, their SDs) is copied to the FrameStatus
    field of the same name: a field added to one and not the other fails here."""
    floats = [f.name for f in dataclasses.fields(FitResult) if f.type in ('float', float)]
    r = FitResult(3, 5_000_000_123, True, 'none', **{n: 0.5 + k for k, n in enumerate(floats)})
    m = FitterProcessor.status_msg(r)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (5, 123) and m.frame_index == 3
    assert {'trunk_lean', 'trunk_lean_sd', 'kappa_sd'} <= set(floats)
    for k, n in enumerate(floats):
        assert getattr(m, n) == 0.5 + k, n
