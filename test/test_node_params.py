"""Node parameters: out-of-range values are refused at start-up (exit 2, a message naming the value, no
traceback) and on set (SetParameters refused with the reason); a node started normally runs and stops
cleanly on SIGINT. The nodes run as processes on an isolated ROS_DOMAIN_ID with localhost discovery.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from gait_bringup.live import find_executable
from gait_bringup.pipeline import Pipeline, default_params_file, load_params
from gait_common import names
from gait_common.errors import ConfigError

pytestmark = pytest.mark.live

ROOT = Path(__file__).resolve().parents[1]
DOMAIN_ID = 150 + os.getpid() % 50
#: A node that refuses its parameters exits well within this (start-up is ~2-3 s).
START_TIMEOUT_S = 60
NODES = {'tracker': ('gait_tracker', 'gait_tracker'), 'keyframes': ('gait_keyframes', 'gait_keyframes'),
         'fitter': ('gait_fitter', 'gait_fitter')}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def ros2() -> str:
    """ros2cli where installed, else the workspace's stand-in (tools/bin/ros2), as env.sh arranges."""
    return shutil.which('ros2', path=_env().get('PATH')) or str(ROOT / 'tools' / 'bin' / 'ros2')


def ros2_run(package: str, executable: str, *ros_args: str) -> subprocess.CompletedProcess:
    cmd = [ros2(), 'run', package, executable, '--ros-args', *ros_args]
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=START_TIMEOUT_S, env=_env(),
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as err:
        pytest.fail(f'{" ".join(cmd)} was still running after {START_TIMEOUT_S} s: a bad parameter must stop '
                    f'it at start-up (output: {err.stdout!r} {err.stderr!r})')


# -- refused at start-up ---------------------------------------------------------------------------
# (package, executable, parameter assignment, texts the message must contain)
REFUSED = [
    ('gait_fitter', 'fitter', 'mode:=bogus', ['mode', "'bogus'"]),
    ('gait_fitter', 'fitter', 'camera_height_m:=-1.0', ['camera_height_m', '-1.0']),
    ('gait_fitter', 'fitter', 'camera_pitch_rad:=2.0', ['camera_pitch_rad', '2.0']),
    ('gait_fitter', 'fitter', 'sync_window_s:=-0.5', ['sync_window_s', '-0.5']),
    ('gait_fitter', 'fitter', 'knee_min:=2.0', ['knee', '2.0']),
    ('gait_keyframes', 'keyframes', 'camera_height_m:=0.0', ['camera_height_m', '0.0']),
    ('gait_keyframes', 'keyframes', 'events.smooth_window_frames:=4', ['smooth_window_frames', '4']),
    ('gait_keyframes', 'keyframes', 'footprints.foot_region_fraction:=0.0', ['foot_region_fraction', '0.0']),
    ('gait_tracker', 'tracker', 'window_px:=4', ['window_px', '4']),
    ('gait_tracker', 'tracker', 'head_fraction:=2.0', ['head_fraction', '2.0']),
    ('gait_tracker', 'tracker', 'input_qos:=fast', ['input_qos', "'fast'"]),
    ('gait_tracker', 'tracker', 'clock_jump_s:=0.0', ['clock_jump_s', '0.0']),
]


@pytest.mark.parametrize('case', REFUSED, ids=[f'{c[1]}:{c[2]}' for c in REFUSED])
def test_out_of_range_parameter_is_refused_at_start_up(case):
    package, executable, assignment, texts = case
    res = ros2_run(package, executable, '-p', assignment)
    out = res.stdout + res.stderr
    assert 'Traceback' not in out, out
    assert res.returncode == 2, (res.returncode, out)
    for t in texts:
        assert t in res.stderr, (t, res.stderr)


def test_out_of_range_parameter_in_a_params_file_is_refused(tmp_path):
    p = tmp_path / 'bad.yaml'
    p.write_text('gait_fitter:\n  ros__parameters:\n    camera_height_m: -2.5\n')
    res = ros2_run('gait_fitter', 'fitter', '--params-file', str(p))
    assert 'Traceback' not in res.stdout + res.stderr
    assert res.returncode == 2 and 'camera_height_m' in res.stderr and '-2.5' in res.stderr, res.stderr


@pytest.mark.parametrize('assignment', ['camera_height_m:=abc', 'camera_height_m:=2', 'publish_model_mask:=3'],
                         ids=['string_for_double', 'integer_for_double', 'integer_for_bool'])
def test_parameter_of_the_wrong_type_is_refused_without_a_traceback(assignment):
    """Refused (exit 2, named) or accepted (the node runs, then stops on SIGINT): never a traceback."""
    cmd = [ros2(), 'run', 'gait_fitter', 'fitter', '--ros-args', '-p', assignment]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                            stdin=subprocess.DEVNULL)
    try:
        out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:  # accepted: the node is running
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
        assert proc.returncode == 0, (proc.returncode, err)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert 'Traceback' not in out + err, out + err
    assert proc.returncode in (0, 2), (proc.returncode, err)
    if proc.returncode == 2:
        assert assignment.split(':=')[0] in err


# -- a misspelt parameter -------------------------------------------------------------------------
# (package, executable, node name, YAML body under ros__parameters, the misspelt key, the nearest valid name)
MISSPELT = [
    ('gait_tracker', 'tracker', 'gait_tracker', 'window_pxx: 7', 'window_pxx', 'window_px'),
    ('gait_keyframes', 'keyframes', 'gait_keyframes', 'events:\n      min_prominance_px: 2.0',
     'events.min_prominance_px', 'events.min_prominence_px'),
    ('gait_fitter', 'fitter', 'gait_fitter', 'camera_hieght_m: 1.2', 'camera_hieght_m', 'camera_height_m'),
    ('gait_tracker', 'segmenter', 'gait_segmenter', "backgroud_video: ''", 'backgroud_video', 'background_video'),
]


@pytest.mark.parametrize('case', MISSPELT, ids=[c[1] for c in MISSPELT])
def test_a_misspelt_parameter_in_a_params_file_is_refused_naming_the_nearest(case, tmp_path):
    """rclpy ignores an override no declared parameter matches; the node refuses it instead (exit 2)."""
    package, executable, node, body, key, nearest = case
    p = tmp_path / 'typo.yaml'
    p.write_text(f'{node}:\n  ros__parameters:\n    input_qos: reliable\n    {body}\n')
    res = ros2_run(package, executable, '--params-file', str(p))
    assert 'Traceback' not in res.stdout + res.stderr, res.stdout + res.stderr
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert f"unknown parameter '{key}'" in res.stderr and f"did you mean '{nearest}'" in res.stderr, res.stderr
    assert str(p) in res.stderr and f'/{node}' in res.stderr, res.stderr
    assert '[INFO]' not in res.stdout + res.stderr, 'a refused node must not say it started'


def test_a_misspelt_parameter_given_with_p_is_refused():
    res = ros2_run('gait_fitter', 'fitter', '-p', 'moed:=per_frame')
    assert res.returncode == 2 and "unknown parameter 'moed'" in res.stderr and "'mode'" in res.stderr, res.stderr


# -- the start-up line --------------------------------------------------------------------------------
#: executable -> (package, node name, subscriptions (topic, QoS with input_qos:=reliable), publications)
START_UP = {
    'tracker': ('gait_tracker', 'gait_tracker',
                [(names.TOPIC_IMAGE, 'reliable, keep_all'), (names.TOPIC_MASK, 'reliable, keep_all')],
                [names.TOPIC_TRACKS]),
    'keyframes': ('gait_keyframes', 'gait_keyframes',
                  [(names.TOPIC_TRACKS, 'reliable, keep_all'), (names.TOPIC_MASK, 'reliable, keep_all'),
                   (names.TOPIC_CAMERA_INFO, 'reliable, keep_all')],
                  [names.TOPIC_CYCLE, names.TOPIC_KEY_FRAMES, names.TOPIC_FOOTPRINTS]),
    'fitter': ('gait_fitter', 'gait_fitter',
               [(names.TOPIC_CYCLE, 'reliable, keep_all'), (names.TOPIC_MASK, 'reliable, keep_all'),
                (names.TOPIC_CAMERA_INFO, 'reliable, keep_all')],
               [names.TOPIC_JOINT_STATES, names.TOPIC_MODEL_MASK, names.TOPIC_STATUS, names.TOPIC_MARKERS,
                f'{names.TOPIC_ROBOT_DESCRIPTION} [transient_local]']),
    'segmenter': ('gait_tracker', 'gait_segmenter', [(names.TOPIC_IMAGE, 'reliable, keep_all')], [names.TOPIC_MASK]),
}
INFO_LINE = re.compile(r'^\[INFO\] \[(\d+\.\d+)\] \[([\w.]+)\]: (.*)$', re.MULTILINE)


def _start_up_lines(text: str, logger: str) -> list[str]:
    return [m.group(3) for m in INFO_LINE.finditer(text) if m.group(2) == logger and m.group(3).startswith('started: ')]


def test_each_node_logs_one_start_up_line_with_its_topics_qos_parameters_and_params_file(tmp_path):
    """Started as a user would (ros2 run, the package's parameter file, a namespace): one INFO line in the ROS
    logging format names the resolved topics with their QoS, the key parameters and the parameter files.

    A second file holds a section for every node (``/**``): a name there may be another node's parameter
    (camera_height_m is the keyframes' and the fitter's, not the tracker's), so a node that has no such
    parameter only warns about it, with the nearest name, and starts.
    """
    shared = tmp_path / 'shared.yaml'
    shared.write_text('/**:\n  ros__parameters:\n    camera_height_m: 1.0\n    input_qso: reliable\n')
    params_file = f'{default_params_file()}, {shared}'
    procs = {}
    for exe, (package, _, _, _) in START_UP.items():
        log = open(tmp_path / f'{exe}.log', 'w+')  # noqa: SIM115 - closed below
        cmd = [ros2(), 'run', package, exe, '--ros-args', '--params-file', str(default_params_file()),
               '--params-file', str(shared), '-r', '__ns:=/cam1', '-p', 'input_qos:=reliable']
        procs[exe] = (subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=_env(),
                                       stdin=subprocess.DEVNULL), log)
    texts: dict[str, str] = {}
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline and len(texts) < len(procs):
            for exe, (proc, log) in procs.items():
                log.flush()
                text = (tmp_path / f'{exe}.log').read_text()
                if _start_up_lines(text, f'cam1.{START_UP[exe][1]}'):
                    texts[exe] = text
                else:
                    assert proc.poll() is None, (exe, text)
            time.sleep(0.2)
    finally:
        for proc, log in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            log.close()
    assert set(texts) == set(procs), {exe: (tmp_path / f'{exe}.log').read_text()[-2000:] for exe in procs}
    for exe, (_, node, subs, pubs) in START_UP.items():
        (line,) = _start_up_lines(texts[exe], f'cam1.{node}')
        assert len(INFO_LINE.findall(texts[exe])) == 1, texts[exe]
        subscribed, published = line.split('; ')[:2]
        assert subscribed.startswith('started: subscribes '), line
        assert published.startswith('publishes '), line
        for topic, qos in subs:
            assert f'/cam1/{topic} [{qos}]' in subscribed, (exe, topic, line)
        for topic in pubs:
            assert f'/cam1/{topic}' in published, (exe, topic, line)
        assert f'{names.TOPIC_DIAGNOSTICS}' in published and '/parameter_events' not in published, line
        assert 'input_qos=reliable' in line, line
        assert line.endswith(f'parameter files {params_file}'), line
        assert re.search(r"^\[WARN\] .*unknown parameter 'input_qso'.*did you mean 'input_qos'", texts[exe], re.M), exe
    assert "'camera_height_m'" in texts['tracker'] and "'camera_height_m'" not in texts['fitter']
    assert 'mode=keyframe' in texts['fitter'] and 'max_backlog_frames=30' in texts['tracker']
    assert 'background_video=; background: ' in texts['segmenter']  # no clip: which model it uses instead


def test_pipeline_refuses_the_same_values():
    """`process` builds the same stages: the same values are refused there, by name."""
    for node, key, value in (('gait_fitter', 'mode', 'bogus'), ('gait_fitter', 'camera_height_m', -1.0),
                             ('gait_tracker', 'window_px', 4), ('gait_keyframes', 'events.smooth_window_frames', 4)):
        params = load_params()
        params[node][key] = value
        with pytest.raises(ConfigError, match=key.split('.')[-1]):
            Pipeline(params)


# -- a running node: parameters refused on set, clean stop on SIGINT ---------------------------------
@pytest.fixture(scope='module')
def rclpy_node():
    import rclpy

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node('gait_param_test', context=ctx)
    node.gait_executor = SingleThreadedExecutor(context=ctx)
    node.gait_executor.add_node(node)
    yield node
    node.gait_executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope='module')
def running(rclpy_node, tmp_path_factory):
    """The three nodes started normally (each with the default parameters): name -> Popen."""
    logs = tmp_path_factory.mktemp('node_logs')
    procs = {}
    for name, (package, _) in NODES.items():
        log = open(logs / f'{name}.log', 'w+')  # noqa: SIM115 - closed below
        procs[name] = subprocess.Popen([find_executable(package, name)], stdout=log, stderr=subprocess.STDOUT,
                                       env=_env(), stdin=subprocess.DEVNULL)
        procs[name].log = log
    services = {f'/{node}/set_parameters' for _, node in NODES.values()}
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        have = {n for n, _ in rclpy_node.get_service_names_and_types()}
        if services <= have:
            break
        dead = {n: p.poll() for n, p in procs.items() if p.poll() is not None}
        assert not dead, (dead, _logs(procs))
        time.sleep(0.2)
    else:
        pytest.fail(f'the nodes did not come up within {START_TIMEOUT_S} s: {_logs(procs)}')
    yield procs
    for p in procs.values():
        if p.poll() is None:
            p.kill()
            p.wait()
        p.log.close()


def _logs(procs) -> dict[str, str]:
    out = {}
    for name, p in procs.items():
        p.log.flush()
        p.log.seek(0)
        out[name] = p.log.read()[-2000:]
    return out


def _call(node, client, request, timeout=10.0):
    assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} is not available'
    future = client.call_async(request)
    node.gait_executor.spin_until_future_complete(future, timeout_sec=timeout)
    assert future.done(), f'{client.srv_name} did not answer within {timeout} s'
    return future.result()


def set_params(node, target: str, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = node.create_client(SetParameters, f'/{target}/set_parameters')
    try:
        req = SetParameters.Request(parameters=[Parameter(k.replace('__', '.'), value=v).to_parameter_msg()
                                                for k, v in values.items()])
        return list(_call(node, client, req).results)
    finally:
        node.destroy_client(client)


def get_param(node, target: str, name: str):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = node.create_client(GetParameters, f'/{target}/get_parameters')
    try:
        (value,) = _call(node, client, GetParameters.Request(names=[name])).values
        return parameter_value_to_python(value)
    finally:
        node.destroy_client(client)


# (node, parameter (__ for .), refused value, texts of the reason)
REFUSED_ON_SET = [
    ('gait_fitter', 'camera_height_m', -1.0, ['camera_height_m', '-1.0']),
    ('gait_fitter', 'mode', 'bogus', ['mode', "'bogus'"]),
    ('gait_fitter', 'knee_max', 0.1, ['knee_max', '0.1']),
    ('gait_keyframes', 'events__smooth_window_frames', 4, ['smooth_window_frames', '4']),
    ('gait_keyframes', 'camera_pitch_rad', 3.0, ['camera_pitch_rad', '3.0']),
    ('gait_tracker', 'window_px', 4, ['window_px', '4']),
    ('gait_tracker', 'sync_window_s', -1.0, ['sync_window_s', '-1.0']),
]


@pytest.mark.parametrize('case', REFUSED_ON_SET, ids=[f'{c[0]}:{c[1]}' for c in REFUSED_ON_SET])
def test_out_of_range_parameter_is_refused_on_set(rclpy_node, running, case):
    target, name, value, texts = case
    before = get_param(rclpy_node, target, name.replace('__', '.'))
    (result,) = set_params(rclpy_node, target, **{name: value})
    assert not result.successful
    for t in texts:
        assert t in result.reason, (t, result.reason)
    assert get_param(rclpy_node, target, name.replace('__', '.')) == before, 'a refused value must not be applied'
    assert all(p.poll() is None for p in running.values()), _logs(running)


def test_wrong_type_on_set_is_refused(rclpy_node, running):
    (result,) = set_params(rclpy_node, 'gait_fitter', camera_height_m='high')
    assert not result.successful and result.reason
    assert running['fitter'].poll() is None


def test_valid_set_is_accepted(rclpy_node, running):
    (result,) = set_params(rclpy_node, 'gait_tracker', head_fraction=0.3)
    assert result.successful, result.reason
    assert get_param(rclpy_node, 'gait_tracker', 'head_fraction') == pytest.approx(0.3)
    (result,) = set_params(rclpy_node, 'gait_keyframes', events__min_prominence_px=1.5)
    assert result.successful, result.reason


def test_start_up_parameters_are_refused_on_set_not_silently_ignored(rclpy_node, running):
    (result,) = set_params(rclpy_node, 'gait_fitter', camera_height_m=1.5)
    assert not result.successful and 'start-up' in result.reason
    assert get_param(rclpy_node, 'gait_fitter', 'camera_height_m') == pytest.approx(1.0)


def test_each_parameter_of_a_batch_is_judged_on_its_own(rclpy_node, running):
    """SetParameters applies each parameter on its own: the good one is set, the bad one refused."""
    good, bad = set_params(rclpy_node, 'gait_fitter', knee_init=1.1, knee_min=5.0)
    assert good.successful and not bad.successful and 'knee' in bad.reason


def test_a_node_started_without_a_params_file_says_so(running):
    """The start-up line of the nodes started with no arguments: default topics, best-effort camera input."""
    def full_logs() -> dict[str, str]:
        for p in running.values():
            p.log.flush()
        return {n: Path(p.log.name).read_text() for n, p in running.items()}

    deadline = time.monotonic() + START_TIMEOUT_S
    logs = full_logs()
    while time.monotonic() < deadline and not all(_start_up_lines(logs[n], node) for n, (_, node) in NODES.items()):
        time.sleep(0.2)
        logs = full_logs()
    for name, (_, node) in NODES.items():
        (line,) = _start_up_lines(logs[name], node)
        assert line.endswith('parameter file none'), line
        assert 'input_qos=sensor_data' in line and f'/{names.TOPIC_MASK} [best_effort, keep_last 5]' in line, line


def test_nodes_stop_cleanly_on_sigint(running):
    """Last in this file: SIGINT (Ctrl-C) ends each node with exit 0 and no traceback."""
    for p in running.values():
        assert p.poll() is None, _logs(running)
        p.send_signal(signal.SIGINT)
    codes = {}
    for name, p in running.items():
        try:
            codes[name] = p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            codes[name] = 'still running 15 s after SIGINT'
    logs = _logs(running)
    assert codes == {name: 0 for name in running}, (codes, logs)
    for name, text in logs.items():
        assert 'Traceback' not in text, (name, text)
