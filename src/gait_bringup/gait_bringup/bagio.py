"""MCAP rosbag2 reading and writing without rosbag2: raw CDR in and out, gait_msgs definitions embedded.

rclpy messages are written as their exact CDR encoding (:func:`serialize_cdr`).
"""

from __future__ import annotations

import array
import importlib
import os
import shutil
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Connection, Nodetype
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gait_common.errors import GaitError


class BagError(GaitError):
    """A bag cannot be opened, read or written; the message says which and why."""


@dataclass
class ReadReport:
    """What a read skipped: filled in while iterating."""

    messages: int = 0
    skipped_unknown_type: dict[str, int] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    truncated: bool = False

    def summary(self) -> str:
        parts = [f'{self.messages} messages read']
        if self.truncated:
            parts.append('the file is truncated or corrupted: read up to the damage')
        for err in self.errors:
            parts.append(err)
        return '; '.join(parts)


def _gait_msgs_dir() -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory

        d = Path(get_package_share_directory('gait_msgs')) / 'msg'
        if d.is_dir():
            return d
    except Exception:  # noqa: BLE001 - fall back to the source tree when the index is not set up
        pass
    d = Path(__file__).resolve().parents[2] / 'gait_msgs' / 'msg'
    return d if d.is_dir() else None


_TYPESTORE = None


def typestore():
    """The rosbags typestore for Jazzy with the gait_msgs types registered."""
    global _TYPESTORE
    if _TYPESTORE is None:
        ts = get_typestore(Stores.ROS2_JAZZY)
        d = _gait_msgs_dir()
        if d is None:
            msg = 'gait_msgs message definitions not found (build the workspace and source env.sh)'
            raise BagError(msg)
        types = {}
        for path in sorted(d.glob('*.msg')):
            types.update(get_types_from_msg(path.read_text(), f'gait_msgs/msg/{path.stem}'))
        ts.register(types)
        _TYPESTORE = ts
    return _TYPESTORE


# Exact CDR of rclpy messages
#
# rclpy's serialize_message on these Jazzy wheels returns the rmw's *estimated* buffer size: bytes past
# the end of the message (8 for a JointState with empty velocity/effort) and alignment gaps hold whatever
# the buffer held before. Truncating its output would still leave that memory in the gaps, and finding
# the true end means walking the message anyway. So messages are converted field by field to rosbags'
# classes and serialised by rosbags, whose serializer sizes the buffer exactly and zeroes every gap. The
# conversion wraps primitive arrays without copying (numpy views of the rclpy array.array / ndarray), so
# an image's pixels are copied once, straight into the output buffer: fewer copies than rclpy's own path
# (message -> C struct -> rmw buffer -> Python bytes).

_DTYPES = {'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'int8': np.int8, 'uint8': np.uint8,
           'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32, 'int64': np.int64,
           'uint64': np.uint64, 'float32': np.float32, 'float64': np.float64}

_Convert = Callable[[Any], Any]  # an rclpy field value -> its rosbags value
_CONVERTERS: dict[str, _Convert] = {}


def _identity(value):
    return value


def _byte_or_char(value):
    # rclpy: `byte` is a length-1 bytes object, `char` an int.
    return value[0] if isinstance(value, (bytes, bytearray)) else value


def _primitive_array(typ: str) -> _Convert:
    dtype = np.dtype(_DTYPES[typ])

    def convert(value):
        if isinstance(value, np.ndarray):
            return value.astype(dtype, copy=False)
        if isinstance(value, array.array) and value.itemsize == dtype.itemsize and typ != 'bool':
            return np.frombuffer(value, dtype=dtype)  # a view: no copy of the data
        if isinstance(value, (bytes, bytearray, memoryview)) and dtype.itemsize == 1:
            return np.frombuffer(value, dtype=dtype)
        if typ == 'byte':  # a list of length-1 bytes objects
            return np.frombuffer(b''.join(value), dtype=dtype)
        return np.asarray(value, dtype=dtype)
    return convert


def _field_converter(ts, desc) -> _Convert:
    kind = desc[0]
    if kind == Nodetype.BASE:
        typ = desc[1][0]
        if typ in ('byte', 'char'):
            return _byte_or_char
        return _identity  # bool, int, float, str
    if kind == Nodetype.NAME:
        typename = desc[1]
        return lambda value: _converter(ts, typename)(value)
    sub = desc[1][0]  # ARRAY (subdesc, length) or SEQUENCE (subdesc, max length)
    if sub[0] == Nodetype.BASE:
        if sub[1][0] in ('string', 'wstring'):
            return list
        return _primitive_array(sub[1][0])
    item = _field_converter(ts, sub)
    return lambda value: [item(v) for v in value]


def _converter(ts, typename: str) -> _Convert:
    """rclpy message of ``typename`` -> the equivalent rosbags message (built once per type)."""
    conv = _CONVERTERS.get(typename)
    if conv is None:
        try:
            cls = ts.types[typename]
            _, fields = ts.fielddefs[typename]
        except KeyError:
            msg = f'message type {typename!r} is not in the typestore; it cannot be written to a bag'
            raise BagError(msg) from None
        parts = [(name, _field_converter(ts, desc)) for name, desc in fields]

        def conv(msg, cls=cls, parts=parts):
            return cls(**{name: f(getattr(msg, name)) for name, f in parts})

        _CONVERTERS[typename] = conv
    return conv


def serialize_cdr(msg, msgtype: str | None = None) -> memoryview:
    """The exact CDR encoding of an rclpy message (4-byte header + payload, nothing after its last byte)."""
    ts = typestore()
    msgtype = msgtype or msgtype_of(msg)
    return ts.serialize_cdr(_converter(ts, msgtype)(msg), msgtype, little_endian=True)


def cdr_stamp_ns(raw: bytes | memoryview) -> int:
    """Header stamp (ns) of a CDR-serialised message that starts with a std_msgs/Header."""
    endian = '<' if raw[1] & 1 else '>'
    sec, nsec = struct.unpack_from(endian + 'iI', raw, 4)
    return sec * 1_000_000_000 + nsec


def ros_message_class(msgtype: str):
    """'pkg/msg/Name' -> the rclpy message class."""
    try:
        pkg, kind, name = msgtype.split('/')
        return getattr(importlib.import_module(f'{pkg}.{kind}'), name)
    except (ValueError, ImportError, AttributeError):
        msg = f'message type {msgtype!r} is not available in this environment'
        raise BagError(msg) from None


def mcap_files(path: str | os.PathLike) -> list[Path]:
    """The MCAP files of a rosbag2 directory (in name order) or a bare ``.mcap`` file."""
    p = Path(path)
    if p.is_dir():
        files = sorted(p.glob('*.mcap'))
        if not files:
            msg = f'{p} is a directory without .mcap files (only MCAP rosbag2 bags are supported)'
            raise BagError(msg)
        return files
    if p.is_file():
        if p.suffix != '.mcap':
            msg = f'{p} is not an .mcap file or a rosbag2 directory'
            raise BagError(msg)
        return [p]
    msg = f'bag {p} does not exist'
    raise BagError(msg)


def read_raw(path: str | os.PathLike, *, topics: Iterable[str] | None = None,
             report: ReadReport | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, msgtype, log_time_ns, cdr_bytes)`` in file order.

    A truncated or corrupted file yields what precedes the damage and records it in ``report``;
    it never raises half-way through for damage (it raises BagError only when nothing can be opened).
    """
    from mcap.reader import NonSeekingReader

    report = report if report is not None else ReadReport()
    wanted = None if topics is None else {t.lstrip('/') for t in topics}
    for file in mcap_files(path):
        try:
            fh = open(file, 'rb')  # noqa: SIM115 - closed in finally, generator lifetime
        except OSError as err:
            msg = f'cannot open {file}: {err}'
            raise BagError(msg) from None
        try:
            reader = NonSeekingReader(fh, validate_crcs=True)
            # File order, streamed: sorting by log time would buffer the whole file before the first
            # message, and damage anywhere would then lose everything before it.
            it = reader.iter_messages(log_time_order=False)
            while True:
                try:
                    schema, channel, message = next(it)
                except StopIteration:
                    break
                except Exception as err:  # noqa: BLE001 - any failure mid-file is damage: keep what was read
                    report.truncated = True
                    report.errors.append(f'{file.name}: stopped at damaged data ({type(err).__name__}: {err})')
                    break
                if wanted is not None and channel.topic.lstrip('/') not in wanted:
                    continue
                if schema is None or channel.message_encoding != 'cdr':
                    key = f'{channel.topic} ({channel.message_encoding})'
                    report.skipped_unknown_type[key] = report.skipped_unknown_type.get(key, 0) + 1
                    continue
                report.messages += 1
                yield channel.topic, schema.name, int(message.log_time), bytes(message.data)
        finally:
            fh.close()


def list_topics(path: str | os.PathLike) -> dict[str, str]:
    """Topic -> msgtype of a bag, from its channels (reads the whole file; bags here are small)."""
    out: dict[str, str] = {}
    for topic, msgtype, _, _ in read_raw(path):
        out.setdefault(topic, msgtype)
    return out


class BagWriter:
    """An MCAP rosbag2 directory with message definitions embedded, written from raw CDR bytes.

    Use as a context manager. The MCAP file is chunked, so a crash mid-run leaves the chunks written
    so far readable by :func:`read_raw`.
    """

    def __init__(self, path: str | os.PathLike, *, overwrite: bool = False, compress: bool = True) -> None:
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                msg = f'output {self.path} exists (pass --overwrite to replace it)'
                raise BagError(msg)
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._closed = False
        if compress:
            # zstd-compressed MCAP chunks: readable by rosbag2, rosbags, mcap and Foxglove alike.
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._conns: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}

    def __enter__(self) -> BagWriter:
        self._writer.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if not self._closed:
            self._writer.close()
            self._closed = True

    def write(self, topic: str, msgtype: str, t_ns: int, cdr: bytes | memoryview) -> None:
        """Append one message (``topic`` with or without a leading slash)."""
        topic = '/' + topic.lstrip('/')
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=typestore())
            self._conns[topic] = conn
        self._writer.write(conn, int(t_ns), cdr)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def write_ros(self, topic: str, msg, t_ns: int) -> None:
        """Append an rclpy message, as its exact CDR encoding (:func:`serialize_cdr`)."""
        msgtype = msgtype_of(msg)
        self.write(topic, msgtype, t_ns, serialize_cdr(msg, msgtype))


def msgtype_of(msg) -> str:
    """'pkg/msg/Name' of an rclpy message instance."""
    mod = type(msg).__module__.split('.')
    return f'{mod[0]}/{mod[1]}/{type(msg).__name__}'
