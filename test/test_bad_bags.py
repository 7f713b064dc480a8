"""Untrusted bags through `process` and `play`, run as the user runs them (subprocesses, `ros2 run` rule).

Truncated, corrupted, garbage, empty, nonexistent bags, bags missing topics and bags with unexpected
types: the commands either give a clear error or process what is readable and report what was skipped;
they never hang (every run has a timeout) and never show a traceback. A `process` killed half-way leaves
an output bag that ``gait_bringup.bagio.read_raw`` reads.
"""

from __future__ import annotations

import ast
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from gait_bringup.bagio import BagWriter, ReadReport, mcap_files, read_raw
from gait_bringup.live import find_executable
from gait_bringup.pipeline import default_params_file
from gait_common import names

ROOT = Path(__file__).resolve().parents[1]
#: No run of `process` or `play` on the small bags here may take longer (they take a few seconds).
TIMEOUT_S = 120


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(150 + os.getpid() % 50)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def run_cmd(exe: str, *args, timeout: float = TIMEOUT_S, cwd=None) -> subprocess.CompletedProcess:
    cmd = [find_executable('gait_bringup', exe), *map(str, args)]
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=_env(), cwd=cwd,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as err:
        pytest.fail(f'{exe} {" ".join(map(str, args))} did not finish within {timeout} s (it must never hang); '
                    f'stdout: {err.stdout!r}, stderr: {err.stderr!r}')


def assert_clean(res: subprocess.CompletedProcess) -> str:
    """No traceback anywhere; returns stdout + stderr for the message checks."""
    text = res.stdout + res.stderr
    assert 'Traceback' not in text, text
    return text


# -- the bags ---------------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def fast_params(tmp_path_factory) -> Path:
    """config/gait.yaml with the fitter's searches off: the same outcomes, a few times faster."""
    data = yaml.safe_load(default_params_file().read_text())
    data['gait_fitter']['ros__parameters'].update(tune_factors=False, tune_width=False, key_frame_time_range_s=0.0)
    p = tmp_path_factory.mktemp('params') / 'fast.yaml'
    p.write_text(yaml.safe_dump(data))
    return p


def _copy_topics(src, dst, *, keep=None, retype=None, garble_every: int = 0) -> Path:
    """Rewrite a bag keeping some topics, replacing others by std_msgs/String, garbling some CDR payloads."""
    rng = np.random.default_rng(0)
    n = 0
    with BagWriter(dst) as w:
        for topic, msgtype, t, raw in read_raw(src):
            name = topic.lstrip('/')
            if keep is not None and name not in keep:
                continue
            if retype and name in retype:
                w.write(topic, 'std_msgs/msg/String', t, serialize_message(String(data='not an image')))
                continue
            if garble_every and name == names.TOPIC_IMAGE:
                n += 1
                if n % garble_every == 0:
                    raw = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
            w.write(topic, msgtype, t, raw)
    return dst


def _write_foreign_mcap(path: Path) -> Path:
    """An MCAP with a type this environment does not know and a JSON channel, written with the mcap library."""
    from mcap.writer import Writer

    with open(path, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2', library='gait test')
        foreign = w.register_schema(name='foo_msgs/msg/Bar', encoding='ros2msg', data=b'int32 x')
        image_schema = w.register_schema(name='sensor_msgs/msg/Image', encoding='ros2msg', data=b'')
        c_foreign = w.register_channel(topic='/camera/image_raw', message_encoding='cdr', schema_id=foreign)
        c_json = w.register_channel(topic='/camera/mask', message_encoding='json', schema_id=image_schema)
        for i in range(10):
            w.add_message(channel_id=c_foreign, log_time=i, publish_time=i, data=b'\x00\x01\x00\x00\x05\x00\x00\x00')
            w.add_message(channel_id=c_json, log_time=i, publish_time=i, data=b'{"height": 1}')
        w.finish()
    return path


def _write_mixed_type_topic(path: Path) -> Path:
    """One topic carrying sensor_msgs/Image *and* a foreign type (10 messages each, interleaved)."""
    from mcap.writer import Writer
    from sensor_msgs.msg import Image

    img = Image(height=2, width=2, encoding='mono8', step=2, data=bytes(4))
    with open(path, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2', library='gait test')
        image_schema = w.register_schema(name='sensor_msgs/msg/Image', encoding='ros2msg', data=b'')
        foreign = w.register_schema(name='foo_msgs/msg/Bar', encoding='ros2msg', data=b'int32 x')
        c_img = w.register_channel(topic='/camera/image_raw', message_encoding='cdr', schema_id=image_schema)
        c_foreign = w.register_channel(topic='/camera/image_raw', message_encoding='cdr', schema_id=foreign)
        for i in range(10):
            w.add_message(channel_id=c_img, log_time=2 * i, publish_time=2 * i, data=serialize_message(img))
            w.add_message(channel_id=c_foreign, log_time=2 * i + 1, publish_time=2 * i + 1,
                          data=b'\x00\x01\x00\x00\x05\x00\x00\x00')
        w.finish()
    return path


@pytest.fixture(scope='module')
def bags(default_bag, tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp('bad_bags')
    (src,) = mcap_files(default_bag)
    data = src.read_bytes()
    out: dict[str, Path] = {'default': default_bag}
    out['truncated'] = d / 'truncated.mcap'
    out['truncated'].write_bytes(data[: len(data) // 2])  # mid-chunk: the chunks are ~56 kB, the cut is anywhere
    bad = bytearray(data)
    mid = len(bad) // 2
    bad[mid:mid + 64] = bytes(64)
    out['corrupted_chunk'] = d / 'corrupted.mcap'
    out['corrupted_chunk'].write_bytes(bytes(bad))
    out['garbage'] = d / 'garbage.mcap'
    out['garbage'].write_bytes(np.random.default_rng(1).integers(0, 256, 100_000, dtype=np.uint8).tobytes())
    out['zero_bytes'] = d / 'zero.mcap'
    out['zero_bytes'].write_bytes(b'')
    out['magic_only'] = d / 'magic.mcap'
    out['magic_only'].write_bytes(data[:8])
    out['nonexistent'] = d / 'does_not_exist'
    out['empty_dir'] = d / 'empty_dir'
    out['empty_dir'].mkdir()
    out['not_mcap'] = d / 'bag.db3'
    out['not_mcap'].write_bytes(b'SQLite format 3\x00')
    out['images_only'] = _copy_topics(default_bag, d / 'images_only', keep={names.TOPIC_IMAGE})
    out['no_images'] = _copy_topics(default_bag, d / 'no_images', keep={names.TOPIC_MASK, names.TOPIC_CAMERA_INFO})
    out['image_as_string'] = _copy_topics(default_bag, d / 'image_as_string', retype={names.TOPIC_IMAGE})
    out['mask_as_string'] = _copy_topics(default_bag, d / 'mask_as_string', retype={names.TOPIC_MASK})
    out['garbled_images'] = _copy_topics(default_bag, d / 'garbled', garble_every=10)
    out['foreign_type'] = _write_foreign_mcap(d / 'foreign.mcap')
    out['mixed_type_topic'] = _write_mixed_type_topic(d / 'mixed.mcap')
    return out


def _outcomes_line(text: str) -> str:
    return next((line for line in text.splitlines() if line.startswith('outcomes:')), '')


def _field(text: str, name: str) -> int:
    line = next(line for line in text.splitlines() if line.startswith(name + ':'))
    return int(line.split(':', 1)[1].split()[0])


# -- process ------------------------------------------------------------------------------------------
# (bag, exit code, texts the output must contain)
PROCESS_CASES = [
    ('nonexistent', 2, ['does not exist']),
    ('empty_dir', 2, ['without .mcap files']),
    ('not_mcap', 2, ['not an .mcap file']),
    ('garbage', 1, ['truncated or corrupted', 'invalid magic', 'no images']),
    ('zero_bytes', 1, ['truncated or corrupted', 'no images']),
    ('magic_only', 1, ['truncated or corrupted', 'no images']),
    ('truncated', 0, ['truncated or corrupted', 'unaccounted:      0']),
    ('corrupted_chunk', 0, ['truncated or corrupted', 'unaccounted:      0']),
    ('no_images', 1, ['no images on camera/image_raw']),
    ('image_as_string', 1, ['80 messages of type std_msgs/msg/String skipped', 'no images']),
    ('foreign_type', 1, ["foo_msgs/msg/Bar", 'skipped:', '/camera/mask (json)', 'no images']),
    ('images_only', 0, ['skipped:no_mask 80', 'unaccounted:      0']),
    ('garbled_images', 0, ['8 sensor_msgs/msg/Image messages could not be decoded', 'frames in:        72',
                           'unaccounted:      0']),
    ('default', 0, ['frames in:        80', 'unaccounted:      0', 'outcomes:']),
]


@pytest.fixture(scope='module')
def processed(bags, fast_params, tmp_path_factory):
    """Each case run once (module scope): name -> (CompletedProcess, output path, seconds)."""
    cache = {}

    def get(name):
        if name not in cache:
            out = tmp_path_factory.mktemp('process_out') / 'out'
            t0 = time.monotonic()
            res = run_cmd('process', bags[name], '-o', out, '--params', fast_params, '--no-progress')
            cache[name] = (res, out, time.monotonic() - t0)
        return cache[name]
    return get


@pytest.mark.parametrize('case', PROCESS_CASES, ids=[c[0] for c in PROCESS_CASES])
def test_process_gives_a_clear_result(processed, case):
    name, code, texts = case
    res, out, _ = processed(name)
    text = assert_clean(res)
    assert res.returncode == code, text
    for t in texts:
        assert t in text, (t, text)
    if res.returncode == 0:
        # What was written is a readable bag and holds one status per frame read.
        report = ReadReport()
        statuses = [1 for topic, *_ in read_raw(out, report=report) if topic.lstrip('/') == names.TOPIC_STATUS]
        assert not report.truncated, report.summary()
        assert len(statuses) == _field(text, 'frames in')


@pytest.mark.parametrize('name', ['truncated', 'corrupted_chunk'])
def test_process_processes_a_damaged_bag_up_to_the_damage(processed, name):
    """The README's promise: a truncated or damaged bag is processed up to the damage, every frame accounted."""
    res, _, _ = processed(name)
    text = assert_clean(res)
    assert res.returncode == 0, text
    assert _field(text, 'frames in') >= 20, text
    assert _field(text, 'unaccounted') == 0


def test_read_raw_reads_a_truncated_bag_up_to_the_cut(bags):
    """bagio level: the bundled bag cut in half keeps the ~10 complete chunks (of ~20) before the cut."""
    report = ReadReport()
    got = list(read_raw(bags['truncated'], report=report))
    assert report.truncated
    assert len(got) >= 100


def test_process_reports_a_mask_topic_of_the_wrong_type(processed):
    """A camera/mask topic of another type is not silently ignored: the input line says it was skipped."""
    res, _, _ = processed('mask_as_string')
    text = assert_clean(res)
    assert res.returncode == 0
    assert 'std_msgs/msg/String' in text and 'mask' in text.split('input:')[-1], text


def test_process_mask_topic_of_the_wrong_type_is_accounted(processed):
    res, _, _ = processed('mask_as_string')
    text = assert_clean(res)
    assert res.returncode == 0, text
    assert 'skipped:no_mask 80' in text and 'unaccounted:      0' in text


def test_process_reports_a_wrong_type_once(processed):
    """A whole topic of the wrong type gives one line with a count, not one error per message."""
    res, _, _ = processed('image_as_string')
    text = assert_clean(res)
    assert text.count('std_msgs/msg/String') <= 2, text


def test_process_refuses_to_overwrite_and_bad_params(bags, tmp_path):
    out = tmp_path / 'exists'
    out.mkdir()
    res = run_cmd('process', bags['default'], '-o', out)
    assert res.returncode == 2 and 'exists' in assert_clean(res)
    bogus = yaml.safe_load(default_params_file().read_text())
    bogus['gait_fitter']['ros__parameters']['mode'] = 'bogus'
    p = tmp_path / 'bogus.yaml'
    p.write_text(yaml.safe_dump(bogus))
    res = run_cmd('process', bags['default'], '-o', tmp_path / 'o1', '--params', p)
    assert res.returncode == 2 and "'bogus'" in assert_clean(res)
    bogus['gait_fitter']['ros__parameters']['mode'] = 'keyframe'
    bogus['gait_keyframes']['ros__parameters']['camera_height_m'] = -1.0
    p.write_text(yaml.safe_dump(bogus))
    res = run_cmd('process', bags['default'], '-o', tmp_path / 'o2', '--params', p)
    assert res.returncode == 2 and 'camera_height_m' in assert_clean(res) and '-1.0' in res.stderr
    res = run_cmd('process', bags['default'], '-o', tmp_path / 'o3', '--params', tmp_path / 'missing.yaml')
    assert res.returncode == 2 and 'cannot read parameters file' in assert_clean(res)


def test_process_rejects_a_parameters_file_that_is_not_a_mapping(bags, tmp_path):
    """A parameters file holding a YAML list is refused with a message (exit 2), not an AttributeError."""
    p = tmp_path / 'list.yaml'
    p.write_text('- a\n- b\n')
    res = run_cmd('process', bags['default'], '-o', tmp_path / 'o', '--params', p)
    text = assert_clean(res)
    assert res.returncode == 2, text


def test_bag_content_is_never_evaluated():
    """No pickle, marshal, eval or exec near bag content; YAML only through safe_load."""
    bad = []
    for path in sorted((ROOT / 'src').rglob('*.py')):
        if '/test/' in str(path):
            continue
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or '']
                bad += [f'{path}:{node.lineno} imports {m}' for m in mods if m.split('.')[0] in ('pickle', 'marshal',
                                                                                                  'shelve', 'dill')]
            elif isinstance(node, ast.Call):
                f = node.func
                name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ''
                if name in ('eval', 'exec') and isinstance(f, ast.Name):
                    bad.append(f'{path}:{node.lineno} calls {name}')
                if name in ('load', 'load_all', 'unsafe_load') and isinstance(f, ast.Attribute) \
                        and isinstance(f.value, ast.Name) and f.value.id == 'yaml':
                    bad.append(f'{path}:{node.lineno} calls yaml.{name} (use yaml.safe_load)')
    assert not bad, bad


# -- a crash mid-run ------------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def long_bag(tmp_path_factory) -> Path:
    from gait_sim.make_bag import BagSpec, write_bag

    p = tmp_path_factory.mktemp('long') / 'bag300'
    write_bag(p, BagSpec(n_frames=300))
    return p


#: Frames in the bag that `process` is killed or interrupted on. Long enough that the first output chunk
#: lands well before the end (the walker leaves the view after about 120 frames, and the empty frames after
#: it still cost the tracker its full time), so the signal arrives while `main()` runs, not during
#: interpreter exit, where Python's default handler would kill the process.
INTERRUPT_FRAMES = 1200


@pytest.fixture(scope='module')
def interrupt_bag(tmp_path_factory) -> Path:
    from gait_sim.make_bag import BagSpec, write_bag

    p = tmp_path_factory.mktemp('long') / f'bag{INTERRUPT_FRAMES}'
    write_bag(p, BagSpec(n_frames=INTERRUPT_FRAMES))
    return p


def _process_popen(in_bag, out, params) -> subprocess.Popen:
    cmd = [find_executable('gait_bringup', 'process'), str(in_bag), '-o', str(out), '--params', str(params),
           '--no-progress']
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                            stdin=subprocess.DEVNULL)


def _wait_for_output(proc, out: Path, min_bytes: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        files = list(out.glob('*.mcap')) if out.is_dir() else []
        if files and files[0].stat().st_size >= min_bytes:
            return
        if proc.poll() is not None:
            pytest.fail(f'process finished before it could be interrupted (exit {proc.returncode}); '
                        'the bag is too short for this machine')
        time.sleep(0.05)
    proc.kill()
    pytest.fail(f'process wrote less than {min_bytes} bytes in {timeout} s')


@pytest.fixture(scope='module')
def killed_output(interrupt_bag, fast_params, tmp_path_factory):
    """`process` on a long bag SIGKILLed once its first output chunks are on disk (well before the end)."""
    out = tmp_path_factory.mktemp('killed') / 'out'
    proc = _process_popen(interrupt_bag, out, fast_params)
    try:
        _wait_for_output(proc, out, 60_000, timeout=TIMEOUT_S)
        alive = proc.poll() is None
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert alive, 'process must still be running when it is killed'
    return out


def test_killed_process_leaves_a_readable_output(killed_output):
    report = ReadReport()
    list(read_raw(killed_output, report=report))  # must not raise
    assert report.truncated, 'a killed writer leaves no MCAP footer: read_raw must say the file is cut'
    assert 'truncated or corrupted' in report.summary()


def test_killed_process_output_holds_the_statuses_written_so_far(killed_output):
    """The chunks written before the SIGKILL are read back: a prefix of the statuses, in frame order."""
    from rclpy.serialization import deserialize_message

    from gait_msgs.msg import FrameStatus

    statuses = [deserialize_message(raw, FrameStatus) for topic, _, _, raw in read_raw(killed_output)
                if topic.lstrip('/') == names.TOPIC_STATUS]
    assert 5 <= len(statuses) < INTERRUPT_FRAMES, len(statuses)  # killed mid-run
    assert [s.frame_index for s in statuses] == list(range(len(statuses)))


@pytest.fixture(scope='module')
def interrupted(interrupt_bag, fast_params, tmp_path_factory):
    """`process` interrupted by Ctrl-C (SIGINT) once its first output chunk is on disk: (exit code, stdout,
    stderr, output)."""
    out = tmp_path_factory.mktemp('interrupted') / 'out'
    proc = _process_popen(interrupt_bag, out, fast_params)
    try:
        _wait_for_output(proc, out, 20_000, timeout=TIMEOUT_S)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, stdout, stderr, out


def test_interrupted_process_closes_its_output(interrupted):
    *_, out = interrupted
    report = ReadReport()
    n = len(list(read_raw(out, report=report)))
    assert not report.truncated and n > 0, report.summary()
    assert (out / 'metadata.yaml').is_file()


def test_interrupted_process_accounts_for_every_frame_it_read(interrupted):
    """Stopped part-way, and each frame read before the stop has its status, in order, none missing."""
    from rclpy.serialization import deserialize_message

    from gait_msgs.msg import FrameStatus

    *_, out = interrupted
    statuses = [deserialize_message(raw, FrameStatus) for topic, _, _, raw in read_raw(out)
                if topic.lstrip('/') == names.TOPIC_STATUS]
    assert 0 < len(statuses) < INTERRUPT_FRAMES, len(statuses)
    assert [s.frame_index for s in statuses] == list(range(len(statuses)))


def test_interrupted_process_exits_without_a_traceback(interrupted):
    """Ctrl-C: exit 130 with a message saying where the partial output is, no traceback."""
    code, stdout, stderr, _ = interrupted
    assert 'Traceback' not in stdout + stderr, stderr
    assert code == 130, (code, stderr)


# -- play ---------------------------------------------------------------------------------------------
PLAY_CASES = [
    ('nonexistent', 2, ['does not exist']),
    ('empty_dir', 2, ['without .mcap files']),
    ('not_mcap', 2, ['not an .mcap file']),
    ('garbage', 1, ['truncated or corrupted', 'invalid magic', 'could be played']),
    ('zero_bytes', 1, ['truncated or corrupted', 'could be played']),
    ('truncated', 0, ['truncated or corrupted', '/camera/image_raw: ']),
    ('corrupted_chunk', 0, ['truncated or corrupted', '/camera/image_raw: ']),
    ('foreign_type', 1, ["'foo_msgs/msg/Bar' is not available", '/camera/mask (json)']),
    ('images_only', 0, ['/camera/image_raw: 80 messages']),
    ('default', 0, ['/camera/image_raw: 80 messages', '/camera/mask: 80 messages']),
]


@pytest.mark.live
@pytest.mark.parametrize('case', PLAY_CASES, ids=[c[0] for c in PLAY_CASES])
def test_play_gives_a_clear_result(bags, case):
    name, code, texts = case
    res = run_cmd('play', bags[name], '-r', '0')
    text = assert_clean(res)
    assert res.returncode == code, text
    for t in texts:
        assert t in text, (t, text)


@pytest.mark.live
def test_play_wait_chain_without_the_nodes_says_what_is_missing_and_plays(bags):
    res = run_cmd('play', bags['default'], '-r', '0', '--wait-chain', '--wait-timeout', '1')
    text = assert_clean(res)
    assert res.returncode == 0, text
    assert 'the chain is not matched after 1.0 s' in res.stderr and 'playing anyway' in res.stderr, text
    for node in ('gait_tracker', 'gait_keyframes', 'gait_fitter'):
        assert f'{node}: no /diagnostics received yet' in res.stderr, text
    assert '/camera/image_raw: 80 messages' in res.stdout, text


@pytest.mark.live
def test_play_max_ahead_without_the_nodes_warns_once_gives_up_each_image_and_finishes(bags):
    res = run_cmd('play', bags['default'], '-r', '0', '--max-ahead', '2', '--ahead-timeout', '0.05')
    text = assert_clean(res)
    assert res.returncode == 0, text
    assert res.stderr.count('no answer on gait/tracks') == 1 and 'is the tracker running?' in res.stderr, text
    assert 'flow: at most 2 images ahead of the chain: 0 answered' in res.stdout, text
    assert '80 given up after 0.05 s' in res.stdout, text
    assert '/camera/image_raw: 80 messages' in res.stdout, text


@pytest.mark.live
def test_play_reports_the_non_cdr_messages_it_skipped(bags):
    """Messages that are not CDR (here JSON) are counted in play's report, like process's."""
    res = run_cmd('play', bags['foreign_type'], '-r', '0')
    text = assert_clean(res)
    assert '/camera/mask (json)' in text, text


@pytest.mark.live
@pytest.mark.parametrize('name', ['garbage', 'zero_bytes'])
def test_play_exits_nonzero_when_nothing_is_playable(bags, name):
    """Nothing readable in the bag is an error for a script calling play, not exit 0."""
    res = run_cmd('play', bags[name], '-r', '0')
    assert_clean(res)
    assert res.returncode != 0


@pytest.mark.live
def test_play_never_publishes_a_message_under_another_type(bags):
    """A topic carrying two types: only the first type's messages are published, the others reported."""
    res = run_cmd('play', bags['mixed_type_topic'], '-r', '0')
    text = assert_clean(res)
    assert '/camera/image_raw: 10 messages' in text, text
    assert 'foo_msgs/msg/Bar' in text, 'the skipped messages are reported'


@pytest.mark.live
def test_play_loop_on_an_unreadable_bag_does_not_hang(bags):
    """--loop over a bag with nothing playable stops with an error instead of spinning forever."""
    cmd = [find_executable('gait_bringup', 'play'), str(bags['garbage']), '--loop', '-r', '0']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                            stdin=subprocess.DEVNULL)
    try:
        stdout, stderr = proc.communicate(timeout=8)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail('play --loop on a garbage bag was still running after 8 s')
    assert 'Traceback' not in stdout + stderr
    assert proc.returncode != 0


@pytest.mark.live
def test_play_is_stopped_cleanly_by_sigint(long_bag):
    cmd = [find_executable('gait_bringup', 'play'), str(long_bag), '-r', '1']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                            stdin=subprocess.DEVNULL)
    try:
        time.sleep(4.0)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert 'Traceback' not in stdout + stderr, stderr
    assert proc.returncode in (0, 130, -signal.SIGINT), (proc.returncode, stderr)


def test_ros2_run_process(bags, tmp_path):
    """The documented `ros2 run gait_bringup process` (ros2cli, or tools/bin/ros2 where there is none)."""
    ros2 = shutil.which('ros2', path=_env().get('PATH')) or str(ROOT / 'tools' / 'bin' / 'ros2')
    res = subprocess.run([ros2, 'run', 'gait_bringup', 'process', str(bags['nonexistent']), '-o', str(tmp_path / 'o')],
                         capture_output=True, text=True, timeout=TIMEOUT_S, env=_env())
    assert res.returncode == 2 and 'does not exist' in assert_clean(res)
