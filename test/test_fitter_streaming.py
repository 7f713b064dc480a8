"""The fitter streaming the frames a key frame releases (what the live node publishes while it fits on).

The fitter's inputs are recorded from the bundled bag going through the pipeline with the node's parameters,
then replayed into two fresh fitters: one returning its outputs call by call, one handing the released frames
to a callback as each is fitted (``FitterProcessor.stream_to``). Both must give the same messages in the same
order; only how they are cut into batches may differ.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from gait_bringup.pipeline import Pipeline, load_params
from gait_common import names

METHODS = ('on_cycle', 'on_mask', 'on_camera_info', 'flush')


@pytest.fixture(scope='module')
def fitter_calls(bag_inputs):
    """(method, message or None) of every call the pipeline made to its fitter on the bundled bag."""
    pipe = Pipeline(load_params())
    calls: list[tuple[str, object]] = []
    for name in METHODS:
        orig = getattr(pipe.fitter, name)

        def recorded(*args, _name=name, _orig=orig, **kwargs):
            calls.append((_name, copy.deepcopy(args[0]) if args else None))
            return _orig(*args, **kwargs)

        setattr(pipe.fitter, name, recorded)
    imgs, masks, infos = (bag_inputs[t] for t in (names.TOPIC_IMAGE, names.TOPIC_MASK, names.TOPIC_CAMERA_INFO))
    for info, img, mask in zip(infos, imgs, masks, strict=True):
        pipe.on_camera_info(info)
        pipe.on_image(img)
        pipe.on_mask(mask)
    pipe.finish()
    assert sum(n == 'on_cycle' for n, _ in calls) == len(imgs)
    return calls


def _replay(calls, *, stream: bool) -> list:
    fitter = Pipeline(load_params()).fitter
    batches: list = []
    if stream:
        fitter.stream_to(batches.append)
    for name, msg in calls:
        out = getattr(fitter, name)(*([copy.deepcopy(msg)] if msg is not None else []))
        if out is not None:
            batches.append(out)
    return batches


def _flat(batches) -> list:
    out = []
    for b in batches:
        out += [('js', m.header.stamp.sec, m.header.stamp.nanosec, tuple(m.position)) for m in b.joint_states]
        out += [('mask', m.header.stamp.sec, m.header.stamp.nanosec, bytes(m.data)) for m in b.model_masks]
        out += [('status', m.header.stamp.sec, m.header.stamp.nanosec, m.frame_index, m.reason,
                 None if np.isnan(m.rqi) else m.rqi) for m in b.statuses]
        out += [('urdf', b.robot_description)] if b.robot_description is not None else []
    return out


def test_streamed_outputs_are_those_returned_call_by_call_in_the_same_order(fitter_calls):
    plain, streamed = _replay(fitter_calls, stream=False), _replay(fitter_calls, stream=True)
    # The messages of each topic, in order (batches differ, so compare per topic and per frame).
    for kind in ('js', 'mask', 'status', 'urdf'):
        a = [x for x in _flat(plain) if x[0] == kind]
        b = [x for x in _flat(streamed) if x[0] == kind]
        assert a == b, kind
    assert len([x for x in _flat(plain) if x[0] == 'status']) == len(fitter_calls) - sum(
        n in ('on_mask', 'on_camera_info', 'flush') for n, _ in fitter_calls)
    # The first key frame releases the frames held for it at once; streamed, they come one by one.
    biggest = max(len(b.statuses) for b in plain)
    assert biggest >= 10
    assert max(len(b.statuses) for b in streamed) == 1


def test_a_fitter_made_by_a_reconfigure_streams_too(fitter_calls):
    from gait_fitter.config import FitterConfig

    fitter = Pipeline(load_params()).fitter
    batches: list = []
    fitter.stream_to(batches.append)
    fitter.reconfigure(FitterConfig())
    assert fitter.fitter.sink is not None
    fitter.stream_to(None)
    assert fitter.fitter.sink is None


def test_frames_released_together_are_streamed_once_each_in_order(monkeypatch):
    """Several frames released in one call (a mask timeout flushes every frame waiting for its mask): what the
    first steps return must go out once, before what a later step streams."""
    from gait_fitter.fitdata import FitResult
    from gait_msgs.msg import GaitCycle

    fitter = Pipeline(load_params()).fitter
    batches: list = []
    fitter.stream_to(batches.append)

    def step(inp):  # the first frame comes back at once; the second releases itself and a held one, streamed
        r = FitResult(inp.frame_index, inp.stamp_ns, False, 'no_mask')
        if inp.frame_index == 0:
            return [r]
        fitter.fitter.sink([r])
        return [FitResult(99, 99_000, False, 'no_mask')]

    monkeypatch.setattr(fitter.fitter, 'step', step)
    for i in range(2):
        c = GaitCycle()
        c.frame_index, c.status = i, 'ok'
        c.header.stamp.nanosec = 1000 * (i + 1)
        fitter.on_cycle(c)
    batches.append(fitter.flush_masks())  # both frames wait for their mask; the timeout releases them together
    assert [s.frame_index for b in batches for s in b.statuses] == [0, 1, 99]
