"""The bundled bag through the chain: offline (`process`) and live (three processes over DDS) agree."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import stamp_ns

from gait_common import names

pytestmark = pytest.mark.live


def _by_stamp(msgs):
    return {stamp_ns(m): m for m in msgs}


def test_process_accounts_for_every_frame(processed, bag_inputs):
    summary, out = processed
    images = bag_inputs[names.TOPIC_IMAGE]
    statuses = out[names.TOPIC_STATUS]
    assert summary.frames_in == len(images)
    assert [stamp_ns(s) for s in statuses] == [stamp_ns(i) for i in images]
    assert [s.frame_index for s in statuses] == list(range(len(images)))


def test_process_one_joint_state_per_fitted_frame_with_the_image_stamp(processed, bag_inputs):
    _, out = processed
    fitted = [stamp_ns(s) for s in out[names.TOPIC_STATUS] if s.outcome == 0]
    js = out[names.TOPIC_JOINT_STATES]
    assert [stamp_ns(j) for j in js] == fitted
    assert len(fitted) >= 0.9 * len(bag_inputs[names.TOPIC_IMAGE])
    for j in js:
        assert list(j.name) == list(names.JOINT_NAMES)
        assert all(math.isfinite(v) for v in j.position)
        assert j.header.frame_id == names.GROUND_FRAME
    masks = out[names.TOPIC_MODEL_MASK]
    assert [stamp_ns(m) for m in masks] == fitted


def test_process_key_frames_match_ground_truth(processed, bag_inputs):
    _, out = processed
    truth = [k.frame_index for k in bag_inputs[names.TOPIC_GT_KEY_FRAMES]]
    found = [k.frame_index for k in out[names.TOPIC_KEY_FRAMES]]
    lag = out[names.TOPIC_CYCLE][-1].lag_frames
    # Key frames closer than the confirmation lag to either end cannot be confirmed.
    n = len(bag_inputs[names.TOPIC_IMAGE])
    expected = [t for t in truth if 3 <= t <= n - 1 - lag]
    assert expected, 'the bundled bag must hold confirmable key frames'
    for t in expected:
        assert min(abs(f - t) for f in found) <= 2, (t, found)
    for f in found:
        assert min(abs(f - t) for t in truth) <= 2, (f, truth)


def test_process_joint_angles_near_ground_truth(processed, bag_inputs):
    _, out = processed
    truth = _by_stamp(bag_inputs[names.TOPIC_GT_JOINT_STATES])
    est = np.array([j.position[4:] for j in out[names.TOPIC_JOINT_STATES]])
    gt = np.array([truth[stamp_ns(j)].position[4:] for j in out[names.TOPIC_JOINT_STATES]])
    # The near leg is larger and its foot lower in the image, so the fitter names the legs (leg_assignment
    # 'auto'): score the assignment it chose, and require it to beat the mirrored one.
    rmse_deg = np.degrees(np.sqrt(np.mean(np.square(est - gt), axis=0)))
    swapped = est[:, [1, 0, 3, 2, 5, 4, 7, 6]]
    rmse_swapped = np.degrees(np.sqrt(np.mean(np.square(swapped - gt), axis=0)))
    detail = {'as fitted': dict(zip(names.JOINT_NAMES[4:], rmse_deg.round(1), strict=True)),
              'l/r swapped': dict(zip(names.JOINT_NAMES[4:], rmse_swapped.round(1), strict=True))}
    # hips and knees within 10 deg RMSE: the chain times the motion model correctly and names the legs
    assert np.all(rmse_deg[:4] < 10.0), detail
    assert float(np.sum(rmse_deg[:4])) < float(np.sum(rmse_swapped[:4])), detail


def test_live_chain_accounts_for_every_frame(live, bag_inputs):
    res, out = live
    images = bag_inputs[names.TOPIC_IMAGE]
    assert res.summary.frames_in == len(images)
    statuses = out[names.TOPIC_STATUS]
    assert sorted(stamp_ns(s) for s in statuses) == [stamp_ns(i) for i in images], res.logs
    fitted = sorted(stamp_ns(s) for s in statuses if s.outcome == 0)
    assert sorted(stamp_ns(j) for j in out[names.TOPIC_JOINT_STATES]) == fitted
    assert all(code in (0, -2) for code in res.returncodes.values()), (res.returncodes, res.logs)


def test_live_and_process_give_the_same_outputs(live, processed_online):
    _, lout = live
    _, pout = processed_online
    for topic in (names.TOPIC_KEY_FRAMES, names.TOPIC_FOOTPRINTS):
        assert [m.frame_index if hasattr(m, 'frame_index') else m.peak_frame_index for m in lout.get(topic, [])] \
            == [m.frame_index if hasattr(m, 'frame_index') else m.peak_frame_index for m in pout.get(topic, [])]
    ls = {stamp_ns(s): (s.outcome, s.reason, s.timing) for s in lout[names.TOPIC_STATUS]}
    ps = {stamp_ns(s): (s.outcome, s.reason, s.timing) for s in pout[names.TOPIC_STATUS]}
    assert ls == ps
    lj = _by_stamp(lout[names.TOPIC_JOINT_STATES])
    pj = _by_stamp(pout[names.TOPIC_JOINT_STATES])
    assert lj.keys() == pj.keys()
    for k in pj:
        assert np.allclose(lj[k].position, pj[k].position, atol=1e-9)


def test_offline_process_releases_the_refined_fit(processed, processed_online):
    """Offline, frames wait for the key frame after them: between two key frames the phase is interpolated
    (online it is extrapolated from the last one), and the same frames are fitted either way."""
    _, off = processed
    _, on = processed_online
    t_off = {stamp_ns(s): s.timing for s in off[names.TOPIC_STATUS] if s.outcome == 0}
    t_on = {stamp_ns(s): s.timing for s in on[names.TOPIC_STATUS] if s.outcome == 0}
    assert t_off.keys() == t_on.keys()
    kfs = sorted(stamp_ns(k) for k in off[names.TOPIC_KEY_FRAMES])
    inside = [t for t in t_off if kfs[0] < t < kfs[-1]]
    assert len(kfs) >= 3 and inside
    assert all(t_off[t] == 'between_key_frames' for t in inside), sorted(set(t_off[t] for t in inside))
    assert all(t_on[t] != 'between_key_frames' for t in inside)
