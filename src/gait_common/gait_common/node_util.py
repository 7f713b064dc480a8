"""rclpy glue of the gait nodes: config parameters, QoS profiles, the stage node skeleton, diagnostics, main()."""

from __future__ import annotations

import dataclasses
import math
import sys
import threading
import time
import typing
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, Generic, Protocol, TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from gait_common.errors import ConfigError
from gait_common.streamcheck import StampCheckConfig
from gait_common.sync import SyncConfig
from gait_common.validate import Range, check_keys, check_value, describe_limits, field_choices, field_range

#: Derived per-frame and event streams: reliable and KEEP_ALL, so nothing between the nodes is lost
#: silently. (With KEEP_LAST, a burst of released frames lost JointStates at the transport while the
#: large model masks of the same burst went through; KEEP_ALL makes the writer wait instead.)
QOS_STREAM = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL,
                        durability=DurabilityPolicy.VOLATILE)
#: Static things (URDF): latched for late joiners.
QOS_LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Inputs with ``input_qos:=reliable``: the publisher profile of `play` and the segmenter.
QOS_INPUT_RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
#: The nodes' subscriptions with ``input_qos:=reliable``: KEEP_ALL, like the internal streams. With KEEP_LAST
#: 100 a node whose executor fell 100 images behind under a burst lost the oldest without a trace (the
#: reader's history overwrote them); a KEEP_ALL reader keeps (and acknowledges) each sample until the
#: callback takes it, and the callbacks only queue for the worker, which sheds and counts. The soak's
#: player publishes with it too (a KEEP_LAST writer discards samples not yet acknowledged).
QOS_INPUT_KEEP_ALL = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_ALL, durability=DurabilityPolicy.VOLATILE)


def _limits_descriptor(description: str, typ, rng: Range | None, choices: tuple[str, ...] | None) -> ParameterDescriptor:
    """A descriptor with the range (integer or floating point, from the field's type) and choices of a parameter.

    ROS ranges are closed: an open bound is the nearest representable value inside it (the next float, the next
    int) and a missing one +-inf (floats) or the int64 limits; ``additional_constraints`` states the exact rule.
    """
    desc = ParameterDescriptor(description=description)
    if typing.get_origin(typ) is tuple:  # a ROS array: rclpy does not enforce a range on it, describe shows it
        args = typing.get_args(typ)
        typ = args[0] if args else None
    desc.additional_constraints = describe_limits(rng, choices, spell_open=True)
    if rng is not None and typ is float:
        lo = -math.inf if rng.lo is None else float(rng.lo)
        hi = math.inf if rng.hi is None else float(rng.hi)
        lo = math.nextafter(lo, math.inf) if rng.lo_open else lo
        hi = math.nextafter(hi, -math.inf) if rng.hi_open else hi
        desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif rng is not None and typ is int:
        lo_i = -sys.maxsize - 1 if rng.lo is None else (math.floor(rng.lo) + 1 if rng.lo_open else math.ceil(rng.lo))
        hi_i = sys.maxsize if rng.hi is None else (math.ceil(rng.hi) - 1 if rng.hi_open else math.floor(rng.hi))
        desc.integer_range = [IntegerRange(from_value=lo_i, to_value=hi_i, step=0)]
    return desc


def _declare(node, name: str, default, descriptor: ParameterDescriptor, label: str, typ,
             rng: Range | None, choices: tuple[str, ...] | None):
    """``node.declare_parameter(...).value``; an override outside the descriptor's range is a ConfigError naming
    ``label``, the value and the range (the node does not start, so the parameter is declared again without the
    range only to read the offending value)."""
    try:
        return node.declare_parameter(name, default, descriptor).value
    except InvalidParameterValueException as err:
        value = node.declare_parameter(name, default, ParameterDescriptor(description=descriptor.description)).value
        check_value(label, value, typ, rng=rng, choices=choices)
        msg = f'{label}: {err}'
        raise ConfigError(msg) from None


class ConfigParameters:
    """Declares one ROS parameter per field of a frozen config dataclass and keeps the config valid.

    Each descriptor carries the field's range or choices (gait_common.validate metadata), so
    ``ros2 param describe`` shows them and rclpy refuses a value out of range. Values are validated by the
    dataclass (``validate`` and its cross-field rules): an invalid value is refused at start-up (ConfigError,
    naming it) and on set (the set is rejected with the same message). A valid set calls ``on_change(new_config)``.
    """

    def __init__(self, node, cls, *, prefix: str = '', on_change=None, skip: tuple[str, ...] = ()) -> None:
        self.node, self.cls, self.prefix, self.on_change = node, cls, prefix, on_change
        self.fields = [f for f in dataclasses.fields(cls) if f.init and f.name not in skip]
        doc = (cls.__doc__ or '').strip().splitlines()[0] if cls.__doc__ else cls.__name__
        hints = typing.get_type_hints(cls)
        values = {}
        for f in self.fields:
            if f.default is not dataclasses.MISSING:
                default = f.default
            elif f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            else:
                msg = f'{cls.__name__}.{f.name} has no default, so it cannot be a ROS parameter'
                raise TypeError(msg)
            if isinstance(default, tuple):
                default = list(default)
            rng, choices = field_range(cls, f.name), field_choices(cls, f.name)
            desc = _limits_descriptor(f'{f.name}: see {cls.__module__}.{cls.__name__} ({doc})', hints.get(f.name),
                                      rng, choices)
            values[f.name] = _declare(node, prefix + f.name, default, desc, f'{cls.__name__}.{f.name}',
                                      hints.get(f.name), rng, choices)
        try:
            self.config = cls(**values)
        except TypeError as err:
            raise ConfigError(f'{cls.__name__}: {err}') from None
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params) -> SetParametersResult:
        changes = {}
        names = {self.prefix + f.name: f for f in self.fields}
        for p in params:
            f = names.get(p.name)
            if f is not None:
                changes[f.name] = p.value
        if not changes:
            return SetParametersResult(successful=True)
        try:
            new = dataclasses.replace(self.config, **changes)
        except (ConfigError, TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.config = new
        if self.on_change is not None:
            self.on_change(new)
        return SetParametersResult(successful=True)


def declare_specs(node, specs) -> dict:
    """Declare node-level parameters (gait_common.params) with their ranges, checked at start-up.

    They are read once, at start-up: a set on a running node is refused (an out-of-range value with
    the reason why, any other value with "restart the node"), never accepted and then ignored.
    """
    values = {}
    by_name = {}
    for spec in specs:
        desc = _limits_descriptor(spec.description, spec.value_type, spec.range, spec.choices)
        v = _declare(node, spec.name, spec.default, desc, spec.name, spec.value_type, spec.range, spec.choices)
        values[spec.name] = spec.check(v)
        by_name[spec.name] = spec

    def on_set(params):
        for p in params:
            spec = by_name.get(p.name)
            if spec is not None:
                try:
                    spec.check(p.value)
                except ConfigError as err:
                    return SetParametersResult(successful=False, reason=str(err))
                if p.value != values[p.name]:
                    return SetParametersResult(
                        successful=False,
                        reason=f'{p.name} is read at start-up only; restart the node with {p.name}:={p.value}')
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return values


def input_qos(kind: str) -> QoSProfile:
    """Camera input QoS of the node subscriptions: ``sensor_data`` (best effort, matches any publisher) or
    ``reliable`` (KEEP_ALL: nothing that reached the node is overwritten before its callback took it)."""
    if kind == 'sensor_data':
        return qos_profile_sensor_data
    if kind == 'reliable':
        return QOS_INPUT_KEEP_ALL
    msg = f"input_qos must be 'sensor_data' or 'reliable', got {kind!r}"
    raise ConfigError(msg)


def qos_warning_callbacks(node, topic: str, *, hint: str = 'Try input_qos:=sensor_data.') -> SubscriptionEventCallbacks:
    """Report a QoS mismatch with the publishers of ``topic`` instead of staying silent."""
    def incompatible(event):
        node.get_logger().error(
            f'{topic}: a publisher has incompatible QoS (policy id {event.last_policy_kind}); '
            f'no data will arrive from it. {hint}')
    return SubscriptionEventCallbacks(incompatible_qos=incompatible)


#: The GIL switch interval of the node processes (s). CPython's default (5 ms) lets a worker thread that
#: runs Python code hold the GIL for 5 ms each time the executor thread gives it up (at every wait and
#: every C call that releases it), so the executor took a few callbacks per 10 ms and the DDS reader
#: queues overflowed under a burst; at 0.5 ms the subscription callbacks keep up.
GIL_SWITCH_INTERVAL_S = 0.0005


def share_gil(interval_s: float = GIL_SWITCH_INTERVAL_S) -> None:
    """Let the executor thread take the GIL back quickly from a busy worker thread (see GIL_SWITCH_INTERVAL_S)."""
    sys.setswitchinterval(interval_s)


def queue_limit(max_backlog: int) -> int:
    """The hard cap of a SerialWorker queue (messages with their payload) for a given ``max_backlog``."""
    return max(4 * int(max_backlog), 120)


class _QueueThread:
    """A daemon thread that works through a deque under a condition until it is stopped and the deque is empty."""

    _cv: threading.Condition
    _queue: deque
    _stop: bool
    _thread: threading.Thread

    def stop(self, timeout: float = 5.0) -> None:
        """Finish what is queued (for up to ``timeout``), then end the thread."""
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        self._thread.join(timeout)

    def _wait_for_work(self) -> bool:
        """With ``self._cv`` held: wait for an item; False once stopped with nothing left."""
        while not self._queue and not self._stop:
            self._cv.wait()
        return bool(self._queue)


class SerialWorker(_QueueThread):
    """Runs a node's processing on one thread, in arrival order, so subscription callbacks return at once.

    When more than ``max_backlog`` sheddable items (frames) wait, the oldest are handed to ``handle``
    with ``shed=True``: the node then reports them (status ``shed``) without the expensive work, so an
    overload is absorbed or shed and counted, never silently dropped by DDS queues.

    The queue is bounded in memory: at most ``max_queue`` messages wait with their payload. When it is
    full (the worker is stuck in one long item while a burst arrives), a new sheddable item is queued as
    ``stub(kind, msg)`` -- what is needed to report it, e.g. the header -- and handled with
    ``shed=True`` in its turn (counted in ``refused`` and ``shed``); a new ``droppable`` item (a mask,
    a camera_info) is dropped and counted in ``dropped``; ``coalesce`` items (timer ticks) are not queued
    twice. Stubs themselves are capped at ``max_stubs``; beyond that (the worker has not taken an item
    for that long) an item is lost, counted in ``lost`` and logged.
    """

    def __init__(self, handle, *, max_backlog: int, max_queue: int | None = None, stub=None,
                 max_stubs: int | None = None, name: str = 'gait_worker', logger=None, alive=None) -> None:
        self.handle = handle
        self.logger = logger
        #: ``alive()`` False = the ROS context is shutting down: a failure then is the shutdown, not a bug.
        self.alive = alive
        #: Messages that could not be handled because the node was shutting down.
        self.unhandled_at_shutdown = 0
        self.max_backlog = max_backlog
        self.max_queue = int(max_queue) if max_queue is not None else queue_limit(max_backlog)
        self.max_stubs = int(max_stubs) if max_stubs is not None else 100 * self.max_queue
        self.stub = stub
        self._queue: deque = deque()
        self._sheddable = 0
        self._full = 0  # queued items that hold their payload
        self._coalesced: dict[str, int] = {}
        self._cv = threading.Condition()
        self._stop = False
        self.shed = 0
        self.refused = 0
        self.dropped: dict[str, int] = {}
        self.lost = 0
        self.max_queued = 0
        self.errors = 0
        self.last_error = ''
        self._last_warning = 0.0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def backlog(self) -> int:
        return self._sheddable

    @property
    def queued(self) -> int:
        """Items waiting, stubs included."""
        return len(self._queue)

    @property
    def queued_full(self) -> int:
        """Items waiting with their payload (at most ``max_queue``)."""
        return self._full

    def submit(self, kind: str, msg, *, sheddable: bool = False, droppable: bool = False,
               coalesce: bool = False) -> bool:
        """Queue one item; False when it was not queued (coalesced, dropped or lost -- each counted)."""
        warn = ''
        with self._cv:
            if coalesce and self._coalesced.get(kind):
                return False
            full = True
            if self._full >= self.max_queue and (sheddable or droppable):
                if droppable:
                    self.dropped[kind] = self.dropped.get(kind, 0) + 1
                    return False
                if len(self._queue) - self._full >= self.max_stubs or self.stub is None:
                    self.lost += 1
                    warn = (f'{kind}: worker queue full ({self._full} messages, '
                            f'{len(self._queue) - self._full} stubs); item lost ({self.lost} so far)')
                    msg = None
                else:
                    msg, full = self.stub(kind, msg), False
                    self.refused += 1
            if not warn:
                self._queue.append((kind, msg, sheddable, full))
                self._sheddable += sheddable
                self._full += full
                if coalesce:
                    self._coalesced[kind] = self._coalesced.get(kind, 0) + 1
                self.max_queued = max(self.max_queued, self._full)
                self._cv.notify()
        if warn:
            self._warn(warn)
            return False
        return True

    def _warn(self, text: str) -> None:
        now = time.monotonic()
        if self.logger is not None and now - self._last_warning > 5.0:
            self._last_warning = now
            self.logger.error(text)

    def _run(self) -> None:
        while True:
            with self._cv:
                if not self._wait_for_work():
                    return
                kind, msg, sheddable, full = self._queue.popleft()
                shed = sheddable and (not full or self._sheddable > self.max_backlog)
                self._sheddable -= sheddable
                self._full -= full
                if kind in self._coalesced:
                    self._coalesced[kind] -= 1
            if shed:
                self.shed += 1
            try:
                self.handle(kind, msg, shed)
            except Exception as err:  # noqa: BLE001 - a bug must not kill the node; it is counted and logged
                if self.alive is not None and not self.alive():
                    # Shutting down (Ctrl-C / SIGTERM shut the context first): publishing fails; say so once.
                    self.unhandled_at_shutdown += 1
                    if self.unhandled_at_shutdown == 1 and self.logger is not None:
                        self.logger.warning('shutting down: the messages still queued are not published')
                    continue
                self.errors += 1
                self.last_error = f'{type(err).__name__}: {err}'
                if self.logger is not None:
                    import traceback

                    self.logger.error(f'processing a {kind} message failed: {self.last_error}\n'
                                      + traceback.format_exc())

    def diagnostics(self) -> dict:
        """The worker's counters for /diagnostics."""
        d: dict[str, int | str] = {'shed': self.shed, 'backlog': self.backlog, 'queued': self.queued,
                                   'max_queued': self.max_queued, 'refused_at_cap': self.refused}
        for kind, n in sorted(self.dropped.items()):
            d[f'dropped.{kind}'] = n
        if self.lost:
            d['lost'] = self.lost
        if self.errors:
            d['errors'] = f'{self.errors} (last: {self.last_error})'
        return d


class PacedPublisher(_QueueThread):
    """Publishes the outputs of a node's frames on a thread of its own, in the order they were queued, at most
    one frame every ``min_interval_s``.

    A stage that releases many held frames at once (the fitter at its first key frame) would otherwise send
    them as one burst of large messages, which the transport can drop (reliable delivery repairs that only
    later, and never if the writer dies first); paced on the worker thread, they would make the frames that
    arrive meanwhile wait for the whole batch. Here the worker queues a frame's messages and goes on; a frame is
    published ``min_interval_s`` after the one before at the earliest, and at once when the stream is no
    faster than that.

    ``put`` blocks while ``max_frames`` frames wait, so a transport that cannot keep up slows the worker down
    (whose own queue then sheds) instead of filling memory. ``stop`` publishes what is queued, then ends the
    thread. A failed publish is counted and logged, or, once ``alive()`` is False (the context is shutting
    down), counted in ``unpublished_at_shutdown`` and said once in the log.
    """

    def __init__(self, *, min_interval_s: float = 0.002, max_frames: int = 128, name: str = 'gait_publisher',
                 logger=None, alive=None, clock=time.monotonic, sleep=time.sleep) -> None:
        if max_frames < 1:
            msg = f'max_frames must be >= 1, got {max_frames}'
            raise ValueError(msg)
        self.min_interval_s = float(min_interval_s)
        self.max_frames = int(max_frames)
        self.logger, self.alive, self._clock, self._sleep = logger, alive, clock, sleep
        self._queue: deque = deque()
        self._frames = 0
        self._cv = threading.Condition()
        self._stop = False
        self._last_frame = -math.inf
        self._busy = False  # a popped item is being published
        self.published_frames = 0
        self.max_queued = 0
        self.errors = 0
        self.last_error = ''
        self.unpublished_at_shutdown = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def queued_frames(self) -> int:
        return self._frames

    def put(self, messages: Sequence[tuple[Any, Any]], *, frame: bool = True) -> None:
        """Queue ``(publisher, message)`` pairs, published together and in this order; ``frame=True`` makes
        them one paced frame, ``frame=False`` goes out right after what is queued before it (markers, URDF)."""
        if not messages:
            return
        with self._cv:
            while frame and self._frames >= self.max_frames and not self._stop:
                self._cv.wait()
            self._queue.append((list(messages), frame))
            self._frames += frame
            self.max_queued = max(self.max_queued, self._frames)
            self._cv.notify_all()

    def flush(self, timeout: float | None = None) -> bool:
        """Wait until everything queued so far is published; False at the timeout."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cv:
            while self._queue or self._busy:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def _run(self) -> None:
        while True:
            with self._cv:
                if not self._wait_for_work():
                    return
                messages, frame = self._queue.popleft()
                self._busy = True
            try:
                if frame:
                    wait = self._last_frame + self.min_interval_s - self._clock()
                    if wait > 0:
                        self._sleep(wait)
                self._publish(messages)
                if frame:
                    self._last_frame = self._clock()
                    self.published_frames += 1
            finally:
                with self._cv:
                    self._frames -= frame
                    self._busy = False
                    self._cv.notify_all()

    def _publish(self, messages) -> None:
        for publisher, msg in messages:
            try:
                publisher.publish(msg)
            except Exception as err:  # noqa: BLE001 - a failed publish must not end the thread; counted, logged
                if self.alive is not None and not self.alive():
                    self.unpublished_at_shutdown += 1
                    if self.unpublished_at_shutdown == 1 and self.logger is not None:
                        self.logger.warning('shutting down: the outputs still queued are not published')
                    continue
                self.errors += 1
                self.last_error = f'{type(err).__name__}: {err}'
                if self.logger is not None:
                    self.logger.error(f'publishing failed: {self.last_error}')

    def diagnostics(self) -> dict:
        """The publisher's counters for /diagnostics."""
        d: dict[str, int | str] = {'publish_queued': self._frames, 'publish_max_queued': self.max_queued}
        if self.errors:
            d['publish_errors'] = f'{self.errors} (last: {self.last_error})'
        return d


#: Topics of every node, not of the stage: left out of :func:`matched_counts`.
SYSTEM_TOPICS = frozenset({'/rosout', '/parameter_events', '/diagnostics'})
#: /diagnostics keys of :func:`matched_counts`, followed by the topic's resolved name.
MATCHED_SUBSCRIBERS, MATCHED_PUBLISHERS = 'matched_subscribers:', 'matched_publishers:'


def matched_counts(node) -> dict[str, int]:
    """How many endpoints DDS has matched to each of ``node``'s own: ``matched_subscribers:<topic>`` per
    publisher, ``matched_publishers:<topic>`` per subscription.

    The ROS graph lists an endpoint as soon as its node is discovered, and matching follows later, by up to
    seconds on a loaded machine: a volatile stream loses what is published before it. Only the node itself
    knows its side of each match, so it reports it here, and a harness compares these counts with the graph
    (:class:`gait_bringup.readiness.ChainWatch`) before it plays anything.
    """
    d: dict[str, int] = {}
    endpoints = [(MATCHED_SUBSCRIBERS, p.topic_name, p.get_subscription_count) for p in node.publishers]
    endpoints += [(MATCHED_PUBLISHERS, s.topic_name, s.get_publisher_count) for s in node.subscriptions]
    for prefix, topic, count in endpoints:
        if topic not in SYSTEM_TOPICS:
            key, n = prefix + topic, count()
            d[key] = min(d.get(key, n), n)  # two endpoints on one topic: the less matched one
    return d


class Diagnostics:
    """Publishes one DiagnosticStatus on /diagnostics at a fixed rate from a callable of key values."""

    def __init__(self, node, name: str, values, *, period_s: float = 1.0) -> None:
        self.node, self.name, self.values = node, name, values
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.level = DiagnosticStatus.OK
        self.message = 'ok'
        self.proc_time_s = 0.0
        self.proc_count = 0
        node.create_timer(period_s, self.publish)

    def timed(self, started: float) -> None:
        self.proc_time_s += time.perf_counter() - started
        self.proc_count += 1

    def warn(self, message: str) -> None:
        self.level, self.message = DiagnosticStatus.WARN, message

    def publish(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        st = DiagnosticStatus(level=self.level, name=self.name, message=self.message,
                              hardware_id=self.node.get_fully_qualified_name())
        kv = dict(self.values())
        if self.proc_count:
            kv['mean_processing_ms'] = f'{1000 * self.proc_time_s / self.proc_count:.2f}'
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in kv.items()]
        arr.status = [st]
        self.pub.publish(arr)


def ros_params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` values among the ROS arguments (``--ros-args ... [--]`` sections) of ``argv``."""
    files: list[str] = []
    in_ros = False
    it = iter(argv)
    for a in it:
        if a == '--ros-args':
            in_ros = True
        elif a == '--':
            in_ros = False
        elif in_ros and a == '--params-file':
            f = next(it, None)
            if f is not None:
                files.append(f)
    return files


#: The command line the node process was started with (what run_node gave rclpy.init; None: sys.argv).
_process_args: list[str] | None = None


def undeclared_overrides(node: Node) -> list[str]:
    """Parameter overrides given to ``node`` (``--params-file`` sections that match it, ``-p``) that it never
    declared: rclpy ignores them silently, so a misspelt name would otherwise change nothing."""
    declared = set(node.list_parameters([], 0).names)
    # rclpy keeps the overrides that apply to this node in Node._parameter_overrides and has no public getter.
    return sorted(n for n in node._parameter_overrides if n not in declared)  # noqa: SLF001


def _flat_keys(params: dict, prefix: str = '') -> set[str]:
    keys: set[str] = set()
    for k, v in params.items():
        keys |= _flat_keys(v, f'{prefix}{k}.') if isinstance(v, dict) else {f'{prefix}{k}'}
    return keys


def shared_only_keys(node: Node, argv: Sequence[str]) -> set[str]:
    """Parameter names that reach ``node`` only through a section of its parameter files meant for every node
    (``/**``, ``/ns/*``: the section's last name is a wildcard), not through one naming it or through ``-p``."""
    import yaml

    shared: set[str] = set()
    own: set[str] = set()
    for path in ros_params_files(argv):
        try:
            with open(path, encoding='utf-8') as f:
                data = yaml.safe_load(f)
        except (OSError, yaml.YAMLError):
            continue  # rcl has already refused a file it cannot read
        for section, body in (data.items() if isinstance(data, dict) else ()):
            params = body.get('ros__parameters') if isinstance(body, dict) else None
            if not isinstance(params, dict):
                continue
            last = str(section).rstrip('/').rsplit('/', 1)[-1]
            if '*' in last:
                shared |= _flat_keys(params)
            elif last == node.get_name():
                own |= _flat_keys(params)
    in_ros, given = False, set()
    for a, b in zip(argv, [*argv[1:], None], strict=True):
        if a in ('--ros-args', '--'):
            in_ros = a == '--ros-args'
        elif in_ros and a in ('-p', '--param') and b and ':=' in b:
            given.add(b.split(':=', 1)[0].rsplit(':', 1)[-1])  # 'node:name:=v' addresses one node by name
    return shared - own - given


def check_overrides(node: Node) -> None:
    """Refuse (ConfigError naming the key and the nearest valid name) an override that no parameter matches.

    A name from a section for every node (``/**``) may belong to another node of the chain: that one is only
    warned about.
    """
    unknown = undeclared_overrides(node)
    if not unknown:
        return
    argv = _process_args if _process_args is not None else sys.argv
    files = ros_params_files(argv)
    source = f' (parameter file{"s" if len(files) > 1 else ""} {", ".join(files)})' if files else ''
    where = f'the parameters given to {node.get_fully_qualified_name()}{source}'
    valid = node.list_parameters([], 0).names
    shared = shared_only_keys(node, argv)
    for key in (k for k in unknown if k in shared):
        try:
            check_keys(valid, [key], where=where)
        except ConfigError as err:
            node.get_logger().warning(f'{err} (in a section for all nodes: ignored here)')
    check_keys(valid, [k for k in unknown if k not in shared], where=where)


def describe_qos(qos: QoSProfile) -> str:
    """``'reliable, keep_all'``, ``'best_effort, keep_last 5'``, ... (durability only when not volatile)."""
    history = qos.history.name.lower()
    if qos.history == HistoryPolicy.KEEP_LAST:
        history += f' {qos.depth}'
    parts = [qos.reliability.name.lower(), history]
    if qos.durability != DurabilityPolicy.VOLATILE:
        parts.append(qos.durability.name.lower())
    return ', '.join(parts)


def start_up_line(node: Node, key_parameters: Sequence[str] = (), *, note: str = '') -> str:
    """What the node does, in one line: topics in and out (resolved names, with QoS), key parameters, ``note``,
    the parameter files."""
    subs = [f'{s.topic_name} [{describe_qos(s.qos_profile)}]' for s in node.subscriptions]
    pubs = []
    for p in node.publishers:
        if p.topic_name == '/parameter_events':
            continue
        latched = p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        pubs.append(p.topic_name + (' [transient_local]' if latched else ''))
    values = []
    for name in key_parameters:
        if node.has_parameter(name):
            v = node.get_parameter(name).value
            values.append(f'{name}={"[" + ", ".join(map(str, v)) + "]" if isinstance(v, (list, tuple)) else v}')
    files = ros_params_files(_process_args if _process_args is not None else sys.argv)
    parts = [f'started: subscribes {", ".join(subs) or "nothing"}', f'publishes {", ".join(pubs) or "nothing"}',
             f'parameters {", ".join(values) or "defaults"}', *([note] if note else []),
             f'parameter file{"s" if len(files) > 1 else ""} {", ".join(files) or "none"}']
    return '; '.join(parts)


def start_up(node: Node, key_parameters: Sequence[str] = (), *, note: str = '') -> None:
    """The end of a node's start-up: refuse undeclared parameter overrides, then log :func:`start_up_line`.

    Call it once every parameter, publisher and subscription exists.
    """
    check_overrides(node)
    node.get_logger().info(start_up_line(node, key_parameters, note=note))


@dataclasses.dataclass(frozen=True)
class _Input:
    handler: Callable
    frames: bool
    activity: bool
    on_refused: Callable | None


class _ResetCount(Protocol):
    @property
    def resets(self) -> int: ...


class StageProcessor(Protocol):
    """What :class:`StageNode` uses of a processor (besides the handlers its subclass subscribes)."""

    @property
    def counters(self) -> _ResetCount: ...

    @property
    def last_reset_reason(self) -> str: ...

    @property
    def pending(self) -> int: ...

    def flush(self) -> Any: ...

    def flush_masks(self) -> Any: ...


P = TypeVar('P', bound=StageProcessor)


class StageNode(Node, Generic[P]):
    """The skeleton of the pipeline stage nodes (tracker, keyframes, fitter) around their processor.

    Subscription callbacks only queue the message for one worker thread (:class:`SerialWorker`), which calls
    the processor in arrival order and publishes what it returns. Under overload frames are shed (counted) and
    the queue is capped. A timer flushes frames whose mask did not come (``mask_timeout_s``) and, for stages
    with ``idle_flush_s``, everything held once the input stops. A parameter change is applied in turn on the
    worker (:meth:`apply_config`). Each processor reset (a clock jump) is logged and reported on /diagnostics.

    A subclass, in ``__init__``: calls ``super().__init__(name, specs)``; builds ``self.processor`` (from
    ``self.stage_params``, ``self.sync_config``, ``self.stamp_config``) and its publishers; subscribes its
    inputs with :meth:`subscribe`; then calls :meth:`start`. It implements :meth:`publish_outputs`,
    :meth:`apply_config` and :meth:`stage_diagnostics`, and may override :meth:`stub`.

    The processor provides ``counters.resets``, ``last_reset_reason``, ``pending`` (frames waiting for their
    mask), ``flush_masks()`` and ``flush()`` (:class:`StageProcessor`), and optionally ``camera_error``.
    """

    processor: P
    #: Created by :meth:`start`.
    worker: SerialWorker
    diag: Diagnostics

    #: Logged once a parameter change has been applied.
    RECONFIGURED = 'parameters changed; processing restarted'
    #: Parameters named in the start-up line.
    KEY_PARAMETERS: tuple[str, ...] = ()

    def __init__(self, node_name: str, specs, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        p = self.stage_params = declare_specs(self, specs)
        self.sync_config = SyncConfig(window_ns=int(p['sync_window_s'] * 1e9))
        self.stamp_config = StampCheckConfig(clock_jump_ns=int(p['clock_jump_s'] * 1e9))
        self.input_qos = input_qos(p['input_qos'])
        self.mask_timeout_s = float(p['mask_timeout_s'])
        #: None: the stage holds nothing beyond the mask wait, so an idle input needs no flush.
        self.idle_flush_s = p.get('idle_flush_s')
        self._inputs: dict[str, _Input] = {}
        self._last_input = time.monotonic()
        self._idle_flushed = False
        self._resets_logged = 0

    # -- for subclasses ------------------------------------------------------------------------------
    def subscribe(self, msg_type, topic: str, kind: str, handler: Callable, *, frames: bool = False,
                  qos: QoSProfile | None = None, activity: bool = True, on_refused: Callable | None = None) -> None:
        """Queue each ``msg_type`` message of ``topic`` for the worker, which calls ``handler``.

        ``frames=True``: the stage's frame input, sheddable; ``handler(msg, shed=...)``. Otherwise a side input
        (mask, camera_info), dropped at the queue cap (``on_refused(msg)`` is then called on the executor
        thread); ``handler(msg)``. ``qos`` defaults to ``input_qos``. ``activity``: the message counts as input
        for the mask timeout and the idle flush. The handler returns the outputs to publish, or None.
        """
        if kind in ('tick', 'config') or kind in self._inputs:
            msg = f'input kind {kind!r} is taken'
            raise ValueError(msg)
        self._inputs[kind] = _Input(handler, frames, activity, on_refused)
        hint = 'Try input_qos:=sensor_data.' if qos is None else 'The gait streams are reliable.'
        profile = self.input_qos if qos is None else qos
        self.create_subscription(msg_type, topic, lambda m: self._submit(kind, m), profile,
                                 event_callbacks=qos_warning_callbacks(self, topic, hint=hint))

    def start(self) -> None:
        """Start the worker, the timers and /diagnostics; check the overrides and log the start-up line."""
        self.worker = SerialWorker(self._handle, max_backlog=int(self.stage_params['max_backlog_frames']),
                                   stub=self.stub, name=self.get_name(), logger=self.get_logger(),
                                   alive=self.context.ok)
        self.create_timer(0.1, lambda: self.worker.submit('tick', None, coalesce=True))
        self.diag = Diagnostics(self, self.get_name(), self._diag_values)
        try:
            start_up(self, self.KEY_PARAMETERS)
        except ConfigError:
            self.worker.stop()
            raise

    def request_reconfigure(self, config) -> None:
        """A ConfigParameters ``on_change``: apply ``config`` on the worker, in turn with the messages."""
        self.worker.submit('config', config)

    def stub(self, _kind: str, msg):
        """What a frame refused at the worker's queue cap keeps (it is handled as shed): by default all of it."""
        return msg

    def publish_outputs(self, out) -> None:
        """Publish what a processor call returned."""
        raise NotImplementedError

    def apply_config(self, config):
        """Hand ``config`` to the processor (on the worker thread); return outputs to publish, or None."""
        raise NotImplementedError

    def stage_diagnostics(self) -> dict:
        """The stage's own key values for /diagnostics (the worker's counters and resets are added)."""
        return {}

    # -- internals ---------------------------------------------------------------------------------
    def _submit(self, kind: str, msg) -> None:
        inp = self._inputs[kind]
        if inp.frames:
            self.worker.submit(kind, msg, sheddable=True)
        elif not self.worker.submit(kind, msg, droppable=True) and inp.on_refused is not None:
            inp.on_refused(msg)

    def _handle(self, kind: str, msg, shed: bool) -> None:
        if kind == 'tick':
            self._tick()
            return
        if kind == 'config':
            self._publish(self.apply_config(msg))
            self.get_logger().info(self.RECONFIGURED)
            return
        inp = self._inputs[kind]
        if inp.activity:
            self._last_input = time.monotonic()
        if not inp.frames:
            self._publish(inp.handler(msg))
            return
        t0 = time.perf_counter()
        self._idle_flushed = False
        self._publish(inp.handler(msg, shed=shed))
        self.diag.timed(t0)

    def _tick(self) -> None:
        idle = time.monotonic() - self._last_input
        if self.idle_flush_s is not None and idle > self.idle_flush_s and not self._idle_flushed:
            # The stream has ended (or paused): release what the stage holds.
            self._idle_flushed = True
            self._publish(self.processor.flush())
        elif self.processor.pending and idle > self.mask_timeout_s:
            self._publish(self.processor.flush_masks())

    def _publish(self, out) -> None:
        if out is not None:
            self.publish_outputs(out)
        resets = self.processor.counters.resets
        if resets != self._resets_logged:
            self._resets_logged = resets
            self.get_logger().warning(self.processor.last_reset_reason)
            self.diag.warn(self.processor.last_reset_reason)

    def _diag_values(self) -> dict:
        d = {**self.stage_diagnostics(), 'resets': self.processor.counters.resets, **self.worker.diagnostics()}
        camera_error = getattr(self.processor, 'camera_error', '')
        if camera_error:
            d['camera'] = camera_error
        d.update(matched_counts(self))
        return d

    def destroy_node(self) -> None:
        worker = getattr(self, 'worker', None)  # None: start() was not reached
        if worker is not None:
            worker.stop()
        super().destroy_node()


def run_node(node_factory, args=None) -> int:
    """The Jazzy main(): init, spin, clean shutdown; a bad parameter exits 2 with a one-line message."""
    global _process_args
    share_gil()
    _process_args = list(args) if args is not None else None
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        try:
            node = node_factory()
        except (ConfigError, ParameterException, TypeError, ValueError) as err:
            # A parameter out of range, of the wrong type or unknown: one line naming it, no traceback.
            print(f'error: {err}', file=sys.stderr)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
