"""`process --prior-only`: the same pipeline with every factor and offset held at its prior, seen in FrameStatus."""

from pathlib import Path

import pytest

from gait_common import names

ROOT = Path(__file__).resolve().parents[3]
DEFAULT_BAG = ROOT / 'bags' / 'default'
FACTORS = ('kappa', 'knee_scale', 'shoulder_scale', 'elbow_scale')


def _statuses(path) -> list:
    from rclpy.serialization import deserialize_message

    from gait_bringup.bagio import read_raw, ros_message_class

    return [deserialize_message(raw, ros_message_class(t))
            for _, t, _, raw in read_raw(path, topics=['/' + names.TOPIC_STATUS])]


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    if not DEFAULT_BAG.exists():
        pytest.fail(f'{DEFAULT_BAG} is missing: regenerate it with `make bag`')
    from gait_bringup.process import main

    out = {}
    for name, flags in (('tuned', []), ('prior', ['--prior-only']), ('prior_online', ['--prior-only', '--online'])):
        bag = tmp_path_factory.mktemp(name) / 'out'
        assert main([str(DEFAULT_BAG), '-o', str(bag), '--no-progress', *flags]) == 0
        out[name] = [s for s in _statuses(bag) if s.outcome == s.OUTCOME_FITTED]
    return out


@pytest.mark.parametrize('run', ['prior', 'prior_online'])
def test_prior_only_reports_every_factor_at_its_prior(runs, run):
    fitted = runs[run]
    assert len(fitted) >= 60, f'only {len(fitted)} frames fitted'
    for s in fitted:
        assert all(getattr(s, f) == 1.0 for f in FACTORS), (s.frame_index, [getattr(s, f) for f in FACTORS])
        assert s.shoulder_offset == 0.0, (s.frame_index, s.shoulder_offset)


def test_prior_only_is_the_same_pipeline_with_tuning_off(runs):
    tuned, prior = runs['tuned'], runs['prior']
    # The tuned run moves at least one factor on the same bag, so the check above is not vacuous ...
    assert any(getattr(s, f) != 1.0 for s in tuned for f in FACTORS) or any(s.shoulder_offset != 0.0 for s in tuned)
    # ... and the prior-only run still fits the same frames with the same timing, height and a good overlap.
    assert [s.frame_index for s in prior] == [s.frame_index for s in tuned]
    assert {s.timing for s in prior} == {s.timing for s in tuned}
    assert all(s.person_height_m > 1.0 for s in prior)
    assert sum(s.rqi for s in prior) / len(prior) > 0.6
