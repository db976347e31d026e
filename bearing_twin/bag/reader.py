"""
Read one bag or a segmented recording, with one-line errors for bad input.

:func:`open_bag` accepts

- a rosbag2 bag directory (``metadata.yaml`` + storage files, MCAP or sqlite3),
- a single ``.mcap`` or ``.db3`` storage file,
- a directory of segments written by :class:`~bearing_twin.bag.recorder.SegmentedRecorder`
  (or any directory whose sub-directories are bags), read in name order. A last segment
  that was never closed (no ``metadata.yaml``, as a SIGKILL leaves it) or cannot be read is
  skipped with a warning; any other unreadable segment is an error.

Every problem raises :class:`~bearing_twin.bag.errors.BagError` with a one-line message.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Callable, Iterable, Iterator

from rosbags.rosbag2 import Reader

from .errors import BagError, one_line, ReaderError
from .format import META_KEY, SIDECAR
from .typestore import decode

STORAGE_SUFFIXES = ('.mcap', '.db3')


def _is_bag_dir(path: Path) -> bool:
    return path.is_dir() and (path / 'metadata.yaml').is_file()


def _storage_files(path: Path) -> list[Path]:
    return sorted(p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES and p.is_file())


@dataclasses.dataclass
class _Segment:
    path: Path
    topics: dict[str, str]
    counts: dict[str, int]
    custom: dict[str, str]
    start_ns: int
    end_ns: int


def _open_segment(path: Path) -> tuple[_Segment, Reader]:
    """Open one bag (directory or storage file); return its summary and the open reader."""
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:
        raise ReaderError(f'{path}: truncated or corrupt bag ({one_line(exc)})') from None
    try:
        meta = getattr(reader.storage, 'metadata', None)
        custom = dict(getattr(meta, 'custom', None) or {})
        topics: dict[str, str] = {}
        counts: dict[str, int] = {}
        for conn in reader.connections:
            old = topics.get(conn.topic)
            if old is not None and old != conn.msgtype:
                raise ReaderError(f'{path}: topic {conn.topic} has two types, {old} and '
                                  f'{conn.msgtype}')
            topics[conn.topic] = conn.msgtype
            counts[conn.topic] = counts.get(conn.topic, 0) + int(conn.msgcount or 0)
        n = reader.message_count
        start, end = (reader.start_time, reader.end_time) if n else (0, 0)
    except Exception as exc:
        _close(reader)
        if isinstance(exc, BagError):
            raise
        raise ReaderError(f'{path}: truncated or corrupt bag ({one_line(exc)})') from None
    return _Segment(path, topics, counts, custom, start, end), reader


def _close(reader: Reader) -> None:
    try:
        reader.close()
    except Exception:  # noqa: S110 - closing a broken reader may fail again
        pass


class Recording:
    """
    One bag or a segmented recording, opened for reading.

    Fields:
        path: what was opened.
        segments: the bag paths read, in order.
        warnings: one line per skipped segment.
        topics: topic name -> message type.
        counts: topic name -> number of messages.
        metadata: the recording's metadata dict (twin recordings), else None.
        start_ns, end_ns: first and last message time, ns.

    """

    def __init__(self, path: Path, segments: list[tuple[_Segment, Reader]],
                 warnings: list[str], metadata: dict | None) -> None:
        self.path = path
        self._readers = {seg.path: reader for seg, reader in segments}
        segments = [seg for seg, _ in segments]
        self._segments = segments
        self.segments = [s.path for s in segments]
        self.warnings = warnings
        self.metadata = metadata
        self.topics: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        for seg in segments:
            for topic, msgtype in seg.topics.items():
                old = self.topics.setdefault(topic, msgtype)
                if old != msgtype:
                    raise ReaderError(f'{path}: topic {topic} is {old} in one segment and '
                                      f'{msgtype} in {seg.path.name}')
                self.counts[topic] = self.counts.get(topic, 0) + seg.counts.get(topic, 0)
        nonempty = [s for s in segments if sum(s.counts.values())]
        self.start_ns = min((s.start_ns for s in nonempty), default=0)
        self.end_ns = max((s.end_ns for s in nonempty), default=0)

    @property
    def message_count(self) -> int:
        """Messages in all segments read."""
        return sum(self.counts.values())

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message, s."""
        return (self.end_ns - self.start_ns) * 1e-9

    def topic_list(self) -> str:
        """Available topics with their types, for error messages."""
        if not self.topics:
            return 'none'
        return ', '.join(f'{t} [{self.topics[t]}]' for t in sorted(self.topics))

    def require(self, topic: str, types: Iterable[str] | None = None) -> str:
        """Return the type of ``topic``; BagError if missing or not one of ``types``."""
        if topic not in self.topics:
            raise ReaderError(f'topic {topic} is not in {self.path} (available: '
                              f'{self.topic_list()})')
        msgtype = self.topics[topic]
        if types is not None and msgtype not in tuple(types):
            raise ReaderError(f'topic {topic} has unsupported type {msgtype} (supported: '
                              f'{", ".join(types)})')
        if not self.counts.get(topic):
            raise ReaderError(f'topic {topic} in {self.path} has no messages')
        return msgtype

    def messages(self, topics: Iterable[str] | None = None
                 ) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield (topic, type, t_ns, CDR bytes) in time order, segment after segment."""
        wanted = None if topics is None else set(topics)
        for seg in self._segments:
            if wanted is not None and not wanted.intersection(seg.topics):
                continue
            reader = self._readers.get(seg.path)
            if reader is None:
                raise ReaderError(f'{self.path} is closed')
            conns = [c for c in reader.connections
                     if wanted is None or c.topic in wanted]
            if not conns:
                continue
            try:
                # an exception of the caller's loop body does not come through the yield
                for conn, t_ns, data in reader.messages(connections=conns):
                    yield conn.topic, conn.msgtype, t_ns, data
            except Exception as exc:
                raise ReaderError(f'{seg.path}: truncated or corrupt bag while reading '
                                  f'({one_line(exc)})') from None

    def close(self) -> None:
        """Close the readers of all segments."""
        readers, self._readers = self._readers, {}
        for reader in readers.values():
            _close(reader)

    def __enter__(self) -> 'Recording':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        if hasattr(self, '_readers'):
            self.close()

    decode = staticmethod(decode)


def _candidates(path: Path) -> list[Path]:
    """Sub-directories of a recording that look like (possibly unfinished) segments."""
    subs = sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith('.'))
    return [p for p in subs if _is_bag_dir(p) or _storage_files(p)]


def _load_sidecar(path: Path) -> dict | None:
    side = path / SIDECAR
    if not side.is_file():
        return None
    try:
        data = json.loads(side.read_text())
        return data.get('metadata') if isinstance(data, dict) else None
    except (OSError, ValueError):
        return None


def _metadata_of(segments: list[tuple[_Segment, Reader]], root: Path | None) -> dict | None:
    for seg, _ in segments:
        text = seg.custom.get(META_KEY)
        if text:
            try:
                value = json.loads(text)
            except ValueError:
                raise ReaderError(f'{seg.path}: corrupt recording metadata (not JSON)') from None
            if isinstance(value, dict):
                return value
    return _load_sidecar(root) if root is not None else None


def _open_all(cands: list[Path], segments: list, warnings: list[str]) -> None:
    for k, cand in enumerate(cands):
        last = k == len(cands) - 1
        if not _is_bag_dir(cand):
            if last:
                warnings.append(f'skipped {cand.name}: segment was never closed '
                                '(recording killed?); its messages are lost')
                continue
            raise ReaderError(f'{cand}: segment has no metadata.yaml but is not the last '
                              'one: the recording is damaged')
        try:
            segments.append(_open_segment(cand))
        except BagError as exc:
            if not last:
                raise
            warnings.append(f'skipped unreadable last segment {cand.name}: {exc}')


def open_bag(path: str | Path, warn: Callable[[str], None] | None = None,
             allow_empty: bool = False) -> Recording:
    """
    Open a bag, a storage file or a directory of segments; see the module docstring.

    Options:
        path: what to open.
        warn: called with one line per skipped segment (default: ignore; they are also in
            ``Recording.warnings``).
        allow_empty: accept a bag without messages (default: BagError 'empty bag').

    """
    path = Path(path)
    warnings: list[str] = []
    if not path.exists():
        raise ReaderError(f'no such bag: {path} does not exist')
    root: Path | None = None
    if path.is_file():
        if path.suffix not in STORAGE_SUFFIXES:
            raise ReaderError(f'{path} is not a bag (expected a bag directory, a directory of '
                              'segments, or a .mcap/.db3 file)')
        segments = [_open_segment(path)]
    elif _is_bag_dir(path):
        segments = [_open_segment(path)]
        root = path.parent if (path.parent / SIDECAR).is_file() else None
    else:
        cands = _candidates(path)
        if not cands:
            files = _storage_files(path)
            if files:
                # An unfinished bag on its own (no metadata.yaml): try the storage file.
                segments = [_open_segment(files[0])]
                warnings.append(f'{path}: no metadata.yaml (recording not closed); '
                                f'read {files[0].name} directly')
            else:
                raise ReaderError(f'{path} is not a bag: no metadata.yaml, no .mcap/.db3 file '
                                  'and no bag segments inside')
        else:
            root = path
            segments = []
            try:
                _open_all(cands, segments, warnings)
            except BagError:
                for _, reader in segments:
                    _close(reader)
                raise
            if not segments:
                raise ReaderError(f'{path}: no readable segment ({len(cands)} found, none closed)')
    if warn is not None:
        for line in warnings:
            warn(line)
    rec = Recording(path, segments, warnings, _metadata_of(segments, root))
    if not allow_empty and rec.message_count == 0:
        rec.close()
        raise ReaderError(f'{path}: empty bag (no messages)')
    return rec
