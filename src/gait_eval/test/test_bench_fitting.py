"""The fitting benchmark's core (gait_eval.bench_fitting) on a tiny synthetic walk: scoring, report, skips."""

import math

import cv2
import numpy as np
import pytest

from gait_common.camera import CameraModel
from gait_eval import bench_fitting as bf

DEG = math.pi / 180
N_FRAMES = 40


@pytest.fixture(scope='module')
def tiny():
    cam = CameraModel.default(320, 240)
    seqs = bf.synthetic_sequences(cam, N_FRAMES, quick=True)  # the nominal walk: kappa = factors = 1
    rows = (('keyframe', {}), ('per_frame', dict(mode='per_frame', per_frame_max_evals=30)), ('prior', bf.PRIOR))
    report = bf.run_benchmark(seqs, rows=rows, lag=3, log=lambda *a: None)
    return seqs, report


def test_joint_errors_resolve_left_right_and_measure_degrees():
    rng = np.random.default_rng(1)
    G = rng.normal(0.0, 0.4, (30, 12))
    e = bf.joint_errors(G, G)
    assert not e['swapped'] and np.allclose(e['rmse'], 0.0)
    # The mirrored pose scores as perfect, flagged as swapped.
    e = bf.joint_errors(bf.mirrored(G), G)
    assert e['swapped'] and np.allclose(e['rmse'], 0.0)
    # A constant 2 deg error on the left knee: 2 deg there, 0 elsewhere; the per-joint figure is max(l, r).
    P = G.copy()
    P[:, 6] += 2 * DEG
    e = bf.joint_errors(P, G)
    assert not e['swapped']
    np.testing.assert_allclose(e['rmse'], [0, 0, 2, 0, 0, 0, 0, 0], atol=1e-9)
    assert bf.per_joint(e['rmse']) == pytest.approx({'hip': 0.0, 'knee': 2.0, 'shoulder': 0.0, 'elbow': 0.0})
    # Torso columns are not scored.
    P[:, :4] += 1.0
    assert bf.joint_errors(P, G)['rmse'][2] == pytest.approx(2.0)


def test_report_structure_and_perfect_knowledge_accuracy(tiny):
    seqs, report = tiny
    (entry,) = report['sequences']
    assert entry['name'] == 'syn_nominal' and entry['group'] == 'synthetic' and entry['frames'] == N_FRAMES
    assert list(entry['rows']) == ['keyframe', 'per_frame', 'prior']
    for r in entry['rows'].values():
        assert set(r['rmse']) == {'hip', 'knee', 'shoulder', 'elbow'}
        assert r['frames'] == N_FRAMES and r['fitted'] >= N_FRAMES - 5
        assert 0.0 < r['iou'] <= 1.0 and r['cpu_ms'] > 0 and r['worst_step_ms'] >= 0
        assert all(math.isfinite(v) and v >= 0 for v in r['rmse'].values())
    # The walk is the normative model itself: the perfectly timed prior is exact ...
    assert all(entry['oracle'][j] < 1e-6 for j in ('hip', 'knee', 'shoulder', 'elbow'))
    # ... and key-frame tuning with true key frames and footprints recovers the angles closely.
    k = entry['rows']['keyframe']
    assert k['rmse']['hip'] < 4 and k['rmse']['knee'] < 4, k['rmse']
    assert k['rmse']['shoulder'] < 4 and k['rmse']['elbow'] < 4, k['rmse']
    assert k['iou'] > 0.8
    s = report['summary']
    assert set(s) == {'synthetic', 'all'}
    assert s['all']['keyframe']['cpu_ratio'] == pytest.approx(1.0)
    assert s['all']['per_frame']['cpu_ratio'] == pytest.approx(
        entry['rows']['per_frame']['cpu_ms'] / k['cpu_ms'])
    # Pooled over one sequence = that sequence.
    assert s['synthetic']['keyframe']['rmse'] == pytest.approx(k['rmse'])


def test_verdicts_and_markdown(tiny, tmp_path):
    seqs, report = tiny
    v = {t: verdict for t, _, verdict in bf.verdicts(report['summary'])}
    assert v['hip RMSE <= 5 deg (keyframe row, synthetic)'] == 'holds'
    assert any(t.startswith('CPU <= per_frame / 5 (keyframe row') for t in v)
    entry = report['sequences'][0]
    frames = bf.overlay_frames(entry, 3)
    assert len(frames) == 3
    png = tmp_path / 'bench' / 'fitting_tiny.png'
    bf.overlay_strip(seqs[0], entry, frames, png)
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 3 * 100 and img.shape[1] > 3 * 100
    md = bf.write_markdown(report, tmp_path / 'fitting.md', machine=bf.machine_info(), command='test', args_text='tiny',
                           overlays=[('tiny', 'bench/fitting_tiny.png')], casia={'skipped': 'no data'},
                           skipped=['DeepMimic sequences: test'], wall_s=1.0)
    assert (tmp_path / 'fitting.md').read_text() == md
    for needle in ('## Targets (keyframe and offline rows)', '| syn_nominal | keyframe |', '| syn_nominal | oracle prior |',
                   '| synthetic | per_frame |', 'Skipped: no data', '**Skipped**: DeepMimic sequences: test',
                   '![tiny](bench/fitting_tiny.png)'):
        assert needle in md, needle


def test_missing_data_is_skipped_with_a_reason(tmp_path):
    cam = CameraModel.default(320, 240)
    seqs, why = bf.deepmimic_sequences(tmp_path, cam, 10)
    assert seqs == [] and 'not found' in why
    assert 'not found' in bf.run_casia(tmp_path, lag=3)['skipped']
