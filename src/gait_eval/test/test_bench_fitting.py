"""The fitting benchmark (gait_eval.bench_fitting): sequences found, rows run through import + process, verdicts."""

import math

import pytest

from gait_eval import bench_fitting as bf


def _row(hk, se, iou=0.8, f1=1.0):
    return {'hip_knee': hk, 'shoulder_elbow': se, 'iou': iou, 'key_frames': {'f1': f1},
            'rmse': dict.fromkeys(('hip', 'knee', 'shoulder', 'elbow'), hk), 'cpu_ms': {'total': 10.0}}


def _results(**seqs):
    return {n: {'rows': {r: _row(*v) for r, v in rows.items()}} for n, rows in seqs.items()}


def _verdict(results, start, mocap=None, dev=()):
    vs = bf.verdicts(results, mocap or list(results), list(dev))
    return next(v for t, _, v in vs if t.startswith(start))


def test_the_live_row_is_held_against_the_live_prior_where_the_run_has_it():
    res = _results(a={'prior': (5.0, 9.0), 'prior_live': (7.0, 9.0), 'offline': (4.9, 8.0), 'live': (6.5, 8.0)},
                   b={'prior': (5.0, 9.0), 'prior_live': (7.0, 9.0), 'offline': (4.9, 8.0), 'live': (6.5, 8.0)})
    # live 6.5 is 1.5 worse than the offline prior but better than the live one
    assert _verdict(res, 'tuned live never worse than the prior with its own phase, live by > 0.2 deg, hip+knee') \
        == 'holds'
    assert _verdict(res, 'tuned offline never worse than the prior with its own phase by > 0.2 deg, hip+knee') \
        == 'holds'


def test_tuned_against_the_prior_within_the_tolerance():
    res = _results(a={'prior': (6.0, 9.0), 'offline': (6.15, 8.0), 'live': (6.3, 8.0)},
                   b={'prior': (6.0, 9.0), 'offline': (5.0, 8.5), 'live': (5.0, 8.5)})
    # offline: +0.15 on a (within 0.2) and better on the mean -> holds; live: +0.3 on a -> misses.
    assert _verdict(res, 'tuned offline never worse than the prior with its own phase by > 0.2 deg, hip+knee') == 'holds'
    assert _verdict(res, 'tuned live never worse than the prior with its own phase by > 0.2 deg, hip+knee') \
        .startswith('misses (worse on a')
    # Within 0.2 everywhere but not better on the mean -> misses.
    res = _results(a={'prior': (6.0, 9.0), 'offline': (6.1, 9.1), 'live': (6.1, 9.1)})
    assert _verdict(res, 'tuned offline never worse than the prior with its own phase by > 0.2 deg, shoulder') \
        == 'misses (not better on the mean)'


def test_absolute_targets_mean_and_each():
    res = _results(a={'prior': (9, 9), 'offline': (4.0, 7.0, 0.8, 1.0), 'live': (6.0, 11.0, 0.7, 1.0)},
                   b={'prior': (9, 9), 'offline': (5.5, 8.5, 0.76, 0.9), 'live': (7.5, 9.0, 0.8, 1.0)})
    assert _verdict(res, 'tuned offline hip+knee RMSE <= 5 deg on the mean') == 'holds'  # mean 4.75, max 5.5
    assert _verdict(res, 'tuned offline shoulder+elbow RMSE <= 8 deg') == 'holds'  # mean 7.75, max 8.5
    v = _verdict(res, 'tuned live hip+knee RMSE <= 5 deg')
    assert v.startswith('misses') and 'b 7.5' in v and 'mean +1.8' in v
    assert _verdict(res, 'tuned live shoulder+elbow RMSE').startswith('misses (mean +2.0, a 11.0')
    assert _verdict(res, 'tuned offline model IoU >= 0.75') == 'holds'
    assert _verdict(res, 'tuned live model IoU >= 0.75') == 'misses on 1 of 2'
    assert _verdict(res, 'key-frame F1(+-2) >= 0.95') == 'misses (b 0.90)'


def test_missing_arm_truth_is_left_out_of_the_arm_targets():
    res = _results(a={'prior': (6, 9), 'offline': (5, 7), 'live': (5, 7)},
                   stroke={'prior': (6, math.nan), 'offline': (5, math.nan), 'live': (5, math.nan)})
    means = bf.group_means(res, ['a', 'stroke'], ('offline',))
    assert means['offline']['shoulder_elbow'] == 7.0 and means['offline']['hip_knee'] == 5.0
    assert _verdict(res, 'tuned offline shoulder+elbow RMSE <= 8') == 'holds'


def test_dev_walks_need_f1_one():
    res = _results(m={'prior': (6, 9), 'offline': (5, 7), 'live': (5, 7)},
                   c1={'offline': (math.nan, math.nan, 0.7, 1.0)}, c2={'offline': (math.nan, math.nan, 0.7, 0.9)})
    assert _verdict(res, 'CASIA-B / DAVIS', mocap=['m'], dev=['c1', 'c2']) == 'misses (c2 0.90)'


@pytest.fixture(scope='module')
def tiny(tmp_path_factory):
    """A data folder with one mocap_renders-style walk (the fitter's own synthesis: cheap and well fitted)."""
    from gait_sim.render_folder import write_synthetic_folder
    from gait_sim.synthesis import synthesize_walk

    data = tmp_path_factory.mktemp('data')
    walk = synthesize_walk(n_frames=56, fps=30.0, cadence_steps_per_min=110, depth_y_m=5.5, start_phase=0.1)
    write_synthetic_folder(data / 'mocap_renders' / 'tiny-walk', walk, bf.render_camera(), name='tiny-walk')
    seqs, skipped = bf.find_sequences(data)
    work = tmp_path_factory.mktemp('work')
    mine = [s for s in seqs if s.name == 'tiny-walk']
    mine[0].plot = True
    # A sequence whose footage is missing fails on its own; the others still run.
    broken = bf.Sequence('broken', 'casia', 'no footage', source=data / 'absent.avi')
    results, failures = bf.run_all([*mine, broken], rows=('prior_true', 'bound', 'prior', 'offline'), work=work, jobs=1,
                                   log=lambda *a: None)
    return seqs, skipped, mine, results, failures


def test_sequences_found_and_absent_ones_named(tiny):
    seqs, skipped, mine, _, _ = tiny
    assert [(s.name, s.group) for s in seqs] == [('tiny-walk', 'mocap'), ('own-synthesis', 'synthetic')]
    text = ' '.join(skipped)
    for what in ('dm-walk-jacket', 'dm-long-walk-slim', 'CASIA-B', 'DAVIS'):
        assert what in text


def test_rows_through_import_and_process(tiny):
    _, _, mine, results, failures = tiny
    assert len(failures) == 1 and failures[0].startswith('broken import')
    assert results['broken']['rows'] == {}
    rows = results['tiny-walk']['rows']
    assert list(rows) == ['prior_true', 'bound', 'prior', 'offline']
    prior = rows['prior']
    assert prior['fitted'] == prior['frames'] > 40
    # --prior-only: every factor and offset exactly at the prior in FrameStatus.
    for f in ('kappa', 'knee_scale', 'shoulder_scale', 'elbow_scale'):
        assert prior['factors'][f] == {'median': 1.0, 'min': 1.0, 'max': 1.0}
    assert prior['factors']['shoulder_offset_deg']['max'] == 0.0
    # The walk is the normative model drawn by the fitter's own body: the prior is close, the overlap high.
    assert rows['prior_true']['hip_knee'] < 2.0
    # The model's scales and offsets fitted to the truth itself can only do better than the prior.
    assert rows['bound']['hip_knee'] <= rows['prior_true']['hip_knee']
    assert set(rows['bound']['bound']) == {'shift', 'hip', 'knee', 'shoulder', 'elbow'}
    for r in ('prior', 'offline'):
        assert rows[r]['hip_knee'] < 8.0 and rows[r]['iou'] > 0.7, (r, rows[r]['hip_knee'], rows[r]['iou'])
        assert rows[r]['key_frames']['f1'] >= 0.8
        assert rows[r]['cpu_ms']['fitter'] > 0 and rows[r]['cpu_ms']['total'] >= rows[r]['cpu_ms']['fitter']
    # The plotted sequence keeps the model masks of its overlay frames for the plotted rows.
    assert sorted(rows['offline']['overlay_masks']) == bf.overlay_frames(
        bf.fit_score.load_ground_truth(bf.Path(results['tiny-walk']['prep']['folder']) / 'gt.json'))


def test_report_and_plots(tiny, tmp_path):
    import cv2

    _, skipped, mine, results, _ = tiny
    machine = bf.machine_info()
    md = bf.write_markdown(tmp_path / 'fitting.md', results, mine, rows=('prior_true', 'bound', 'prior', 'offline'),
                           machine=machine, command='test', wall_s=1.0, skipped=skipped, plots=[], jobs=1)
    assert '## Targets' in md and '## Data sources and licences' in md
    assert '| tiny-walk |' in md and 'prior, true phase' in md and 'tuned offline' in md
    assert 'tuned offline never worse than the prior with its own phase' in md
    # The bound is a row of the angle tables and the per-joint table (with its fitted factors), not of the IoU one.
    tables = {t.split('**')[0]: t for t in md.split('\n\n**')[1:]}
    assert bf.LABELS['bound'] in tables['hip+knee RMSE (deg)'] and bf.LABELS['bound'] not in tables['model IoU']
    assert f'| tiny-walk | {bf.LABELS["bound"]}' in md and '| shift ' in md
    lines = bf.headline(results, ['tiny-walk'], ('prior', 'offline'))
    assert lines[1].startswith('tiny-walk') and lines[-1].startswith('mean')
    bf.curve_plot(results, 'tiny-walk', tmp_path / 'curves.png', rows=('prior', 'offline'))
    bf.overlay_plot(results, 'tiny-walk', tmp_path / 'overlay.png')
    for name in ('curves.png', 'overlay.png'):
        img = cv2.imread(str(tmp_path / name))
        assert img is not None and img.shape[0] > 100 and img.std() > 10
