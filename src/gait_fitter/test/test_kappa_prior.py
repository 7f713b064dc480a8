"""The hip factor kappa from footprint steps: a measurement pooled with its prior, implausible steps rejected.

Synthetic walks of the fitter's own body with a known kappa; the footprints are the walk's true contacts (their
floor points and image positions), optionally one displaced.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_fitter.fitting import CycleInfo, FitInput, FitResult, FitterConfig, FootprintInfo, GaitFitter, KeyFrameInfo
from gait_fitter.render import SilhouetteRenderer
from gait_sim.synthesis import SyntheticWalk, synthesize_walk

CAM = CameraModel.default(320, 240)
LAG = 3
KAPPA = 1.2


@pytest.fixture(scope='module')
def walk() -> tuple[SyntheticWalk, list[np.ndarray]]:
    w = synthesize_walk(n_frames=60, fps=25.0, height_m=1.75, depth_y_m=5.0, start_phase=0.5 - 11 / 28,
                        half_period_s=0.56, kappa=KAPPA)
    r = SilhouetteRenderer(w.body, CAM)
    return w, [r.render(p) for p in w.poses]


def _fit(w: SyntheticWalk, masks: list[np.ndarray], fps: list[FootprintInfo], **kw: object
         ) -> tuple[GaitFitter, list[FitResult]]:
    stamps = (w.times * 1e9).astype(np.int64)
    cfg: dict[str, object] = dict(release='end', search_budget=0, hold_max_frames=300, window_frames=300,
                                  search_max_frames=8, arm_max_evals=40,
                                  first_key_frame_phase=float(w.key_frame_phases[0] % 1.0),
                                  footprint_foot_fraction=w.body.heel_m / w.body.foot_length_m)
    cfg.update(kw)
    fitter = GaitFitter(FitterConfig(**cfg), CAM)  # type: ignore[arg-type]
    res: list[FitResult] = []
    for n in range(w.n_frames):
        kfs = tuple(KeyFrameInfo(int(k), int(stamps[k])) for k in w.key_frame_indices if k <= n - LAG)[-8:]
        fpi = tuple(f for f in fps if f.peak_frame_index <= n - LAG)[-8:]
        res += fitter.step(FitInput(n, int(stamps[n]), masks[n], CycleInfo(kfs, fpi, None)))
    res += fitter.flush()
    return fitter, [r for r in res if r.fitted]


def test_correct_footprints_give_the_true_kappa_with_a_posterior_sd(walk):
    w, masks = walk
    fitter, res = _fit(w, masks, w.footprint_infos(CAM))
    kap = np.array([r.kappa for r in res])
    sd = np.array([r.kappa_sd for r in res])
    assert not fitter.placement.step_rejections
    measured = [k for k in fitter.timeline.key_frames if k.source == 'footprints']
    assert len(measured) >= 3
    both = np.isfinite(sd)
    assert both.sum() >= len(res) // 2  # the frames between footprint key frames
    assert np.all(np.abs(kap[both] - KAPPA) < 0.04), kap[both]
    prior = fitter.config.kappa_sd
    assert np.all((sd[both] > 0) & (sd[both] < 0.6 * prior)), sd[both]
    # the published SD is the pooled posterior's
    assert sd[both][-1] == pytest.approx(fitter.placement.kappa_posterior(fitter.person.knee)[1], rel=1e-6)


def test_a_grossly_wrong_footprint_does_not_drag_kappa(walk):
    """One footprint 0.45 m ahead of where the foot was (a contact attached to the wrong foot or key frame):
    the two steps it makes are rejected for the silhouette's estimate, with a reason, and kappa stays near
    the truth on every frame (pooled with the good steps and the prior but kept, the bad pair moves it ~0.1)."""
    w, masks = walk
    fitter, res = _fit(w, masks, w.footprint_infos(CAM, shift={2: 0.45}))
    why = fitter.placement.step_rejections
    assert len(why) >= 1, why
    assert all('footprint step' in v for v in why.values())
    assert all(k.source == 'silhouette' for k in fitter.timeline.key_frames if k.index in why)
    kap = np.array([r.kappa for r in res])
    assert np.all(np.abs(kap - KAPPA) < 0.04), kap
    # the frames whose kappa blends a silhouette estimate publish no SD; the others the footprints' posterior
    sd = np.array([r.kappa_sd for r in res])
    assert np.isnan(sd).any() and np.isfinite(sd).any()


def test_the_posterior_sd_shrinks_with_evidence(walk):
    """No footprint: the prior; the first footprints only, then all of them, then more precise ones: smaller."""
    w, masks = walk
    fps = w.footprint_infos(CAM)
    f_all, _ = _fit(w, masks, fps)
    f_few, _ = _fit(w, masks, fps[:3])
    sds = [f.placement.kappa_posterior(f.person.knee)[1] for f in (f_few, f_all)]
    n = [sum(k.source == 'footprints' for k in f.timeline.key_frames) for f in (f_few, f_all)]
    assert n[0] < n[1]
    prior = f_all.config.kappa_sd
    assert prior > sds[0] > sds[1] > 0, sds
    # the same evidence measured 4 times more precisely
    k = f_all.person.knee
    sharp = GaitFitter(FitterConfig(footprint_step_sd_m=f_all.config.footprint_step_sd_m / 4), CAM).placement
    steps = [kf.step_m for kf in f_all.timeline.key_frames if kf.source == 'footprints']
    assert all(sharp.footprint_kappa(s, k)[1] == pytest.approx(f_all.placement.footprint_kappa(s, k)[1] / 4,
                                                                 rel=0.05) for s in steps)
    # the textbook precision sum
    prec = 1 / prior ** 2 + sum(1 / f_all.placement.footprint_kappa(s, k)[1] ** 2 for s in steps)
    assert sds[1] == pytest.approx(1 / math.sqrt(prec), rel=1e-6)


def test_prior_only_keeps_kappa_at_one_without_an_sd(walk):
    w, masks = walk
    _, res = _fit(w, masks, w.footprint_infos(CAM), prior_only=True)
    assert all(r.kappa == 1.0 and math.isnan(r.kappa_sd) for r in res)
