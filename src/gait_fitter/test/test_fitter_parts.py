"""The fitter's parts through their public interfaces: scheduler, release policies, timeline, placement."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_fitter.config import FitterConfig
from gait_fitter.fitdata import (
    TIMING_AFTER,
    TIMING_BEFORE,
    TIMING_BETWEEN,
    CycleInfo,
    FitInput,
    FootprintInfo,
    Frame,
    KeyFrameInfo,
    admit,
)
from gait_fitter.motion import MotionModel
from gait_fitter.person import Person
from gait_fitter.placement import Placement
from gait_fitter.release import AtEnd, NextKeyFrame, ReleasePolicy, release_policy
from gait_fitter.scheduler import FACTORS, KEY_INSTANTS, PLACEMENT, Scheduler
from gait_fitter.scoring import Scorer
from gait_fitter.timeline import Timeline

NS = 1_000_000_000


# --------------------------------------------------------------------------------------------------
# scheduler
# --------------------------------------------------------------------------------------------------
def _job(stats, log, name, renders):
    try:
        for _ in range(renders):
            stats['renders'] += 1
            log.append(name)
            yield
    finally:
        log.append(name + ' closed')


def test_scheduler_runs_by_priority_then_arrival_within_the_budget():
    stats, log, done = {'renders': 0}, [], []
    s = Scheduler(stats, lambda: done.append(len(log)))
    s.queue(FACTORS, _job(stats, log, 'f', 3))
    s.queue(PLACEMENT, _job(stats, log, 'p1', 2))
    s.queue(KEY_INSTANTS, _job(stats, log, 'k', 2))
    s.queue(PLACEMENT, _job(stats, log, 'p2', 1))
    s.run(3)
    assert [e for e in log if 'closed' not in e] == ['p1', 'p1', 'p2'] and stats['renders'] == 3
    assert s.pending(below=KEY_INSTANTS)  # p2 has rendered, but ends only when advanced once more
    s.run(2)
    assert not s.pending(below=KEY_INSTANTS) and s.pending(below=FACTORS)
    s.run(0)  # to the end
    assert [e for e in log if 'closed' not in e] == ['p1', 'p1', 'p2', 'k', 'k', 'f', 'f', 'f']
    assert not s.pending() and len(done) == 4  # on_done after each search


def test_scheduler_limits_factor_searches_and_drop_closes_the_started_ones():
    stats, log = {'renders': 0}, []
    s = Scheduler(stats)
    s.queue(FACTORS, _job(stats, log, 'f', 10))
    s.queue(PLACEMENT, _job(stats, log, 'p', 1))
    s.run(8, refine_limit=3)
    # the placement search takes its render (and ends), then the factor search gets 3 - 1 more
    assert log.count('f') == 2 and log.count('p') == 1
    s.run(8, refine_limit=3)
    assert log.count('f') == 5
    s.drop()
    assert 'f closed' in log and not s.pending()


# --------------------------------------------------------------------------------------------------
# release policies
# --------------------------------------------------------------------------------------------------
def _frames(n, valid=True):
    sil = admit(FitInput(0, 0, np.pad(np.ones((40, 10), bool), 20), CycleInfo()), None, camera_fixed=False,
                min_person_px=1)[0].sil
    return [Frame(i, i * NS // 10, (80, 50), sil if valid else None, '' if valid else 'no_mask') for i in range(n)]


def test_release_policies_pick_the_frames_due():
    assert type(release_policy(FitterConfig())) is ReleasePolicy
    assert isinstance(release_policy(FitterConfig(release='next_key_frame')), NextKeyFrame)
    assert isinstance(release_policy(FitterConfig(release='end')), AtEnd)
    frames = _frames(6)
    imm, nxt, end = ReleasePolicy(4), NextKeyFrame(4), AtEnd(4)
    for p in (imm, nxt, end):
        for f in frames:
            p.hold(f)
    last_kf = frames[3].stamp
    assert [f.index for f in imm.due(last_kf, busy=True)] == list(range(6))
    # next_key_frame: the frames before the last key frame, unless searches are pending (then only the overflow)
    assert [f.index for f in nxt.due(last_kf, busy=True)] == [0, 1]
    assert [f.index for f in nxt.due(last_kf, busy=False)] == [2]
    assert [f.index for f in nxt.held] == [3, 4, 5]
    # end: only the overflow beyond hold_max_frames; the searches wait until the hold is full
    assert end.search_first and not imm.search_first
    assert [f.index for f in end.due(last_kf, busy=False)] == [0, 1]
    assert not end.searches_wait(searched=False)  # 4 held = hold_max
    end.held.popleft()
    assert end.searches_wait(searched=False) and not end.searches_wait(searched=True)
    assert not imm.searches_wait(searched=False)


def test_frames_before_the_first_key_frame_expire_and_the_warmup_holds():
    p = ReleasePolicy(2, hold_for_first_search=True)
    for f in [*_frames(1, valid=False), *_frames(4)]:
        p.hold(f)
    out = p.expire_before_key_frames()
    assert [(r.frame_index, r.reason) for r in out] == [(0, 'no_mask'), (0, 'no_gait_cycle'), (1, 'no_gait_cycle')]
    assert [f.index for f in p.held] == [2, 3]
    p.first_key_frame()
    assert p.warming_up()  # 2 held <= hold_max
    p.hold(_frames(5)[4])
    assert not p.warming_up() and not p.warming_up()  # beyond hold_max: the warm-up ends for good
    q = ReleasePolicy(2)
    q.first_key_frame()
    assert not q.warming_up()


# --------------------------------------------------------------------------------------------------
# timeline
# --------------------------------------------------------------------------------------------------
def _kfi(index, t_s):
    return KeyFrameInfo(index, int(round(t_s * NS)))


def test_timeline_phases_between_before_and_after_key_frames():
    tl = Timeline(FitterConfig())
    # 0.5 s half period; the key frame at 1.5 s is missed (so the one at 2.0 s is two half cycles on)
    assert tl.update(CycleInfo((_kfi(10, 0.5), _kfi(20, 1.0)), (), 0.5), lambda fp: None)
    assert not tl.update(CycleInfo((_kfi(20, 1.0), _kfi(40, 2.0)), (), 0.5), lambda fp: None)
    assert [(k.half, k.phase, k.lead_side) for k in tl.key_frames] == [(0, 0.0, 'r'), (1, 0.5, 'l'), (3, 0.5, 'l')]
    tl.refresh_half_period()
    assert tl.half_period == 0.5
    t = tl.timing(int(0.7 * NS), 0.0)
    assert t.timing == TIMING_BETWEEN and (t.prev, t.next) == (10, 20) and t.phase_abs == pytest.approx(0.2)
    assert [k.index for k, _ in t.kappa_w] == [10]  # nearest key frame: the first half of the interval
    assert [k.index for k, _ in tl.timing(int(0.8 * NS), 0.0).kappa_w] == [20]
    assert tl.timing(int(1.5 * NS), 0.0).phase_abs == pytest.approx(1.0)  # interpolated over two half cycles
    before = tl.timing(int(0.25 * NS), 0.0)
    assert before.timing == TIMING_BEFORE and before.phase_abs == pytest.approx(-0.25) and before.prev == -1
    after = tl.timing(int(2.25 * NS), math.pi)
    assert after.timing == TIMING_AFTER and after.phase_abs == pytest.approx(1.75) and after.yaw == math.pi
    tl.set_phase0(0.5)  # the other leg assignment: every phase moves by half a cycle
    assert [k.lead_side for k in tl.key_frames] == ['l', 'r', 'r']
    assert tl.timing(int(0.7 * NS), 0.0).phase_abs == pytest.approx(0.7)


def test_timeline_pivot_foot_follows_the_key_frame_steps():
    tl = Timeline(FitterConfig())
    tl.update(CycleInfo((_kfi(10, 0.5),), (), 0.5), lambda fp: None)
    kf = tl.key_frames[0]
    kf.step_m, kf.lead_xy, kf.trail_xy = 0.6, np.array([1.0, 5.0]), np.array([0.4, 5.0])
    u = np.array([1.0, 0.0])
    assert tl.stance(kf, 0.3, u)[0] == 'r' and np.allclose(tl.stance(kf, 0.3, u)[1], [1.0, 5.0])
    side, xy = tl.stance(kf, 1.2, u)  # the next half cycle: the other foot, a step further
    assert side == 'l' and np.allclose(xy, [1.6, 5.0])
    side, xy = tl.stance(kf, -0.5, u)  # before the key frame: the trailing foot
    assert side == 'l' and np.allclose(xy, [0.4, 5.0])


def _fp(i, t_s, x):
    return FootprintInfo(i, int(round(t_s * NS)), (0.0, 0.0), i - 3, i + 3, (x, 5.0))


def _floor(fp):
    return np.asarray(fp.floor_xy, float)


@pytest.mark.parametrize('confirm', [1, 2])
def test_timeline_finds_a_turn_after_the_confirming_steps_and_starts_a_pass(confirm):
    tl = Timeline(FitterConfig(turn_confirm_steps=confirm))
    xs = [0.0, 0.7, 1.4, 2.1, 1.4, 0.7]  # three steps there, then back
    seen = []
    for i, x in enumerate(xs):
        tl.update(CycleInfo((), (_fp(10 * i, 0.5 * i, x),), 0.5), _floor)
        seen.append(tl.turn_at)
    first = 4 + confirm - 1  # the footprint index that confirms it
    assert all(t is None for t in seen[:first]) and seen[first] == int(round(0.5 * 3.5 * NS))
    tl.add_frame(_frames(1)[0])
    tl.start_pass(tl.turn_at)
    assert tl.turns == 1 and tl.key_frames == [] and len(tl.window) == 0
    assert sorted(tl.footprints) == [40, 50]  # those after the turn stay
    # a walk straight on, or turn_min_step_m = 0, never turns
    for cfg, xs in ((FitterConfig(), [0.0, 0.7, 1.4, 2.1, 2.8]), (FitterConfig(turn_min_step_m=0.0), [0.0, 0.7, 0.0, -0.7])):
        tl = Timeline(cfg)
        for i, x in enumerate(xs):
            tl.update(CycleInfo((), (_fp(10 * i, 0.5 * i, x),), 0.5), _floor)
        assert tl.turn_at is None


def test_half_period_from_key_frames_else_default():
    tl = Timeline(FitterConfig(default_half_period_s=0.6))
    assert tl.current_half_period() == 0.6
    tl.update(CycleInfo((_kfi(0, 0.0), _kfi(11, 0.44), _kfi(33, 1.32)), (), None), lambda fp: None)
    assert [k.half for k in tl.key_frames] == [0, 1, 3]
    assert tl.current_half_period() == pytest.approx(0.44)
    tl.update(CycleInfo((), (), 0.5), lambda fp: None)  # upstream's wins
    assert tl.current_half_period() == 0.5


# --------------------------------------------------------------------------------------------------
# placement
# --------------------------------------------------------------------------------------------------
def _placement(**kw):
    cfg = FitterConfig(**kw)
    person = Person(1.75)
    scorer = Scorer(cfg, person, {'renders': 0}, CameraModel.default(320, 240))
    tl = Timeline(cfg)
    return Placement(cfg, MotionModel.load(), person, tl, scorer, Scheduler(scorer.stats)), tl


def test_kappa_and_step_are_inverse_and_prior_only_holds_kappa_at_one():
    pl, tl = _placement()
    for kappa in (0.6, 1.0, 1.3):
        step = pl.step_for_kappa(kappa, 1.1)
        assert 0.2 < step < 1.2
        assert pl.kappa_for_step(step, 1.1) == pytest.approx(kappa, abs=0.01)
    assert pl.step_for_kappa(1.3, 1.0) > pl.step_for_kappa(1.0, 1.0)  # a larger hip swing, a longer step
    tl.update(CycleInfo((_kfi(0, 0.0),), (), 0.5), lambda fp: None)
    kf = tl.key_frames[0]
    assert pl.kappa_of(kf, 1.0) == 1.0  # no step yet
    kf.step_m = pl.step_for_kappa(1.3, 1.0)
    assert pl.kappa_of(kf, 1.0) == pytest.approx(1.3, abs=0.01)
    pl0, tl0 = _placement(prior_only=True)
    tl0.update(CycleInfo((_kfi(0, 0.0),), (), 0.5), lambda fp: None)
    tl0.key_frames[0].step_m = kf.step_m
    assert pl0.kappa_of(tl0.key_frames[0], 1.0) == 1.0


def test_heading_from_the_footprint_progression_and_soles_behind_the_footprint_point():
    pl, tl = _placement(footprint_foot_fraction=0.5)
    assert pl.heading() == 0.0
    for i, x in enumerate((2.0, 1.3)):
        tl.update(CycleInfo((), (_fp(10 * i, 0.5 * i, x),), 0.5), _floor)
    assert pl.heading() == math.pi  # toward the image left
    fp = tl.footprints[0]
    b = pl.person.body
    sole = pl.footprint_sole(fp, 0.0)
    assert sole == pytest.approx([2.0 - (0.5 * b.foot_length_m - b.heel_m), 5.0])
