"""
Batched CDR decoding of the input messages of a bag, with numpy.

A rig bag carries tens of thousands of messages per input topic, and all messages of a topic
usually share one layout: the same frame_id, joint names and array lengths, only the stamp
and the numbers differ. Such messages are decoded together here: the layout of one message
is read field by field (OMG CDR, little endian, after the 4-byte encapsulation header;
offsets and alignment are relative to the body, which starts after that header), then every
message of the same length whose constant bytes equal those of the first is read with one
numpy view per field. A message that fits no layout (big endian, different names, odd
padding, corrupt) is left to the caller's per-message path (:func:`.codec.input_parts`,
which falls back to rosbags' deserialiser).

Types: ``sensor_msgs/msg/JointState``, ``geometry_msgs/msg/WrenchStamped``,
``std_msgs/msg/Float64`` (the inputs) and ``std_msgs/msg/Float64MultiArray`` (read back from
the outputs; its layout's constant bytes are the dimensions). No rosbags here.
"""

from __future__ import annotations

import dataclasses
import struct
from typing import Sequence

import numpy as np

JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
FLOAT64 = 'std_msgs/msg/Float64'
FLOAT64_ARRAY = 'std_msgs/msg/Float64MultiArray'
TYPES = (JOINT_STATE, WRENCH, FLOAT64, FLOAT64_ARRAY)

HEAD = 4
"""Bytes of the encapsulation header before the CDR body."""

MAX_LAYOUTS = 8
"""
Distinct layouts decoded per batch (and twice as many messages tried for one): the messages
of any further layouts are read one by one.
"""

_U32 = struct.Struct('<I').unpack_from


class LayoutError(ValueError):
    """The bytes are not a little-endian message of the expected type."""


@dataclasses.dataclass(frozen=True)
class Layout:
    """
    Where the fields of one message are (absolute byte offsets, encapsulation included).

    Fields:
        size: length of the message, bytes (trailing padding included).
        end: offset after the last field (bytes after it are padding, ignored).
        stamp: offset of the header stamp (sec int32, nanosec uint32), or -1 (no header).
        names: JointState joint names (constant within a layout; the frame_id and a
            Float64MultiArray's dimensions are in the constant bytes too).
        arrays: name -> (offset, count) of each float64 field or sequence, in order.

    """

    size: int
    end: int
    stamp: int
    names: tuple[str, ...] = ()
    arrays: tuple[tuple[str, int, int], ...] = ()

    def variable(self) -> np.ndarray:
        """Return a mask of the bytes that may differ between messages of this layout."""
        mask = np.zeros(self.size, dtype=bool)
        mask[self.end:] = True  # trailing padding: not read, whatever it holds
        if self.stamp >= 0:
            mask[self.stamp:self.stamp + 8] = True
        for _, offset, count in self.arrays:
            mask[offset:offset + 8 * count] = True
        return mask


class _Body:
    """Cursor over a CDR body (positions relative to the body, as CDR aligns)."""

    def __init__(self, data: bytes) -> None:
        if len(data) < HEAD or data[0] != 0 or data[1] != 1:
            raise LayoutError('not little-endian CDR')
        self.data = data
        self.size = len(data) - HEAD
        self.pos = 0

    def align(self, n: int) -> None:
        self.pos += -self.pos % n

    def take(self, n: int) -> int:
        """Return the absolute offset of the next ``n`` bytes and skip them."""
        if n < 0 or self.pos + n > self.size:
            raise LayoutError('truncated message')
        at = HEAD + self.pos
        self.pos += n
        return at

    def u32(self) -> int:
        self.align(4)
        return _U32(self.data, self.take(4))[0]

    def string(self) -> str:
        n = self.u32()
        if n == 0:
            raise LayoutError('string without its terminating NUL')
        at = self.take(n)
        return self.data[at:at + n - 1].decode()

    def doubles(self) -> tuple[int, int]:
        n = self.u32()
        if n > self.size:
            raise LayoutError('bad sequence length')
        if n:
            self.align(8)
        return self.take(8 * n), n

    def header(self) -> int:
        stamp = self.take(8)
        self.string()  # frame_id: constant within a layout
        return stamp


def layout(msgtype: str, data: bytes) -> Layout:
    """Return the layout of one message of ``msgtype``; LayoutError if it has none here."""
    body = _Body(data)
    try:
        if msgtype == FLOAT64:
            return Layout(len(data), body.take(8) + 8, -1, (), (('data', HEAD, 1),))
        if msgtype == FLOAT64_ARRAY:
            n = body.u32()
            if n > body.size:
                raise LayoutError('bad dimension count')
            for _ in range(n):
                body.string()  # label
                body.u32()  # size
                body.u32()  # stride
            body.u32()  # data_offset
            at, count = body.doubles()
            return Layout(len(data), HEAD + body.pos, -1, (), (('data', at, count),))
        stamp = body.header()
        if msgtype == WRENCH:
            body.align(8)
            at = body.take(48)
            return Layout(len(data), at + 48, stamp, (), (('wrench', at, 6),))
        if msgtype == JOINT_STATE:
            n = body.u32()
            if n > body.size:
                raise LayoutError('bad name count')
            names = tuple(body.string() for _ in range(n))
            arrays = []
            for field in ('position', 'velocity', 'effort'):
                at, count = body.doubles()
                arrays.append((field, at, count))
            return Layout(len(data), HEAD + body.pos, stamp, names, tuple(arrays))
    except (UnicodeDecodeError, struct.error) as exc:
        raise LayoutError(str(exc)) from None
    raise LayoutError(f'no batched decoding of {msgtype}')


@dataclasses.dataclass
class Group:
    """
    Messages of one layout, decoded together.

    Fields:
        layout: their layout.
        rows: their indices in the batch given to :func:`decode`.
        stamps: header stamps, ns (int64; zeros for types without a header).
        arrays: field name -> (rows x count) float64 values.

    """

    layout: Layout
    rows: np.ndarray
    stamps: np.ndarray
    arrays: dict[str, np.ndarray]


def decode(msgtype: str, datas: Sequence[bytes]) -> tuple[list[Group], np.ndarray]:
    """
    Decode the messages ``datas`` of one type in groups of one layout each.

    Returns the groups and the indices of the messages left over (no layout here, or one of
    more than :data:`MAX_LAYOUTS`), in order: the caller reads those one by one.
    """
    n = len(datas)
    sizes = np.fromiter(map(len, datas), dtype=np.int64, count=n)
    left = np.ones(n, dtype=bool)
    rest: list[int] = []
    groups: list[Group] = []
    start = 0
    tries = 0
    while tries < 2 * MAX_LAYOUTS and len(groups) < MAX_LAYOUTS:
        tries += 1
        todo = np.flatnonzero(left[start:])
        if not todo.size:
            break
        first = start + int(todo[0])
        start = first
        try:
            lay = layout(msgtype, datas[first])
        except LayoutError:
            rest.append(first)
            left[first] = False
            continue
        same = np.flatnonzero(left & (sizes == lay.size))
        block = np.frombuffer(b''.join([datas[i] for i in same.tolist()]), dtype=np.uint8)
        block = block.reshape(same.size, lay.size)
        keep = ~lay.variable()
        ref = np.frombuffer(datas[first], dtype=np.uint8)
        match = np.all(block[:, keep] == ref[keep], axis=1)
        rows = same[match]
        block = block[match]
        left[rows] = False
        groups.append(Group(lay, rows, _stamps(block, lay.stamp), _arrays(block, lay)))
    rest.extend(np.flatnonzero(left).tolist())
    return groups, np.array(sorted(rest), dtype=np.int64)


def _stamps(block: np.ndarray, at: int) -> np.ndarray:
    if at < 0:
        return np.zeros(block.shape[0], dtype=np.int64)
    sec = np.ascontiguousarray(block[:, at:at + 4]).view('<i4').reshape(-1)
    nsec = np.ascontiguousarray(block[:, at + 4:at + 8]).view('<u4').reshape(-1)
    return sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)


def _arrays(block: np.ndarray, lay: Layout) -> dict[str, np.ndarray]:
    out = {}
    for name, at, count in lay.arrays:
        raw = np.ascontiguousarray(block[:, at:at + 8 * count])
        out[name] = raw.view('<f8').reshape(block.shape[0], count).astype(np.float64)
    return out


def numbers(msgtype: str, data: bytes, field: str) -> np.ndarray:
    """Return the float64 array ``field`` of one message; LayoutError if it has no layout."""
    lay = layout(msgtype, data)
    for name, at, count in lay.arrays:
        if name == field:
            return np.frombuffer(data, dtype='<f8', count=count, offset=at).astype(np.float64)
    raise LayoutError(f'{msgtype} has no field {field}')
