"""
Bag writers: one rosbag2 bag (:class:`BagWriter`) and a segmented recording.

A rosbags Writer killed with SIGKILL leaves nothing readable (the MCAP index and the bag's
``metadata.yaml`` are written on close). :class:`SegmentedRecorder` therefore writes a
recording as a directory of complete bags, ``seg_00000/``, ``seg_00001/``, ..., and closes
the open one every ``segment_s`` seconds of wall time, so a crash loses at most the open
segment. Each segment carries the recording's metadata (JSON) in its own ``custom_data``,
and the directory holds the same metadata in ``recording.json``.
"""

from __future__ import annotations

import atexit
import functools
import json
import math
import os
from pathlib import Path
import queue
import shutil
import threading
import time
from typing import Any, Callable
import weakref

from rosbags.rosbag2 import StoragePlugin, Writer

from .errors import WriterError
from .format import FORMAT, META_KEY, SEGMENT_KEY, SIDECAR
from .typestore import typestore

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}


@functools.lru_cache(maxsize=None)
def _msgdef(msgtype: str) -> tuple[str, str]:
    store = typestore()
    if msgtype not in store.types:
        raise WriterError(f'unknown message type {msgtype!r} (not in the ROS 2 Jazzy type store)')
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)


def storage_plugin(storage: str) -> StoragePlugin:
    """Map 'mcap' or 'sqlite3' to the rosbags storage plugin."""
    try:
        return STORAGES[storage]
    except KeyError:
        raise WriterError(f'unknown storage {storage!r} (use mcap or sqlite3)') from None


class BagWriter:
    """
    One rosbag2 bag (version 9) written with rosbags; connections are added on first use.

    Options:
        path: bag directory to create (must not exist).
        storage: 'mcap' (default, as in Jazzy) or 'sqlite3'.
        custom_data: string key/values stored in the bag's ``metadata.yaml``.

    """

    def __init__(self, path: str | Path, storage: str = 'mcap',
                 custom_data: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        plugin = storage_plugin(storage)
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=plugin)
            for key, value in (custom_data or {}).items():
                self._writer.set_custom_data(key, value)
            self._writer.open()
        except Exception as exc:  # rosbags raises WriterError, OSError, ...
            raise WriterError(f'cannot create bag {self.path}: {exc}') from None
        self._connections: dict[tuple[str, str], Any] = {}
        self.count = 0

    def set_custom_data(self, key: str, value: str) -> None:
        """Set a string in the bag's ``custom_data`` (written when the bag is closed)."""
        self._writer.set_custom_data(key, value)

    def connection(self, topic: str, msgtype: str) -> Any:
        """Return the connection of (topic, type), added to the bag on first use."""
        key = (topic, msgtype)
        conn = self._connections.get(key)
        if conn is None:
            msgdef, rihs01 = _msgdef(msgtype)
            conn = self._writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs01)
            self._connections[key] = conn
        return conn

    def write(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """Write one message: CDR bytes ``data`` stamped ``t_ns`` (ns)."""
        conn = self._connections.get((topic, msgtype)) or self.connection(topic, msgtype)
        self._writer.write(conn, int(t_ns), data)
        self.count += 1

    def abort(self) -> None:
        """Drop the bag: close its storage and delete its directory."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.abort()
            except Exception:  # noqa: S110 - best effort, the directory goes anyway
                pass
        shutil.rmtree(self.path, ignore_errors=True)

    def close(self) -> None:
        """Write the index and ``metadata.yaml``; the bag is complete afterwards."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except Exception as exc:
            raise WriterError(f'cannot close bag {self.path}: {exc}') from None


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=str) + '\n')
    os.replace(tmp, path)


class SegmentedRecorder:
    """
    A recording as a directory of complete bags, each closed after ``segment_s`` seconds.

    Options:
        directory: recording directory; created, or an existing empty directory.
        storage: 'mcap' (default) or 'sqlite3'.
        segment_s: wall-clock life of a segment, s (> 0; default 5 s). A segment is closed
            on the first write after that time, or by a background thread if no write comes.
        metadata: JSON-serialisable dict stored with every segment (e.g. node parameters
            and the bearing definition).
        clock: wall clock in s (for tests); default ``time.monotonic``.
        background: finish segments in a background thread (default True): ``write``
            then never waits for a segment's index and ``metadata.yaml`` to be written
            (tens of ms), and an expired segment is closed even when no message arrives.
            Without it, segments are closed synchronously by ``write`` and ``close``.
            sqlite3 connections cannot change threads, so with sqlite3 storage segments
            are always closed synchronously (by the first write after ``segment_s``).

    ``write`` and ``close`` may be called from any thread (one lock guards the writer).

    """

    def __init__(self, directory: str | Path, storage: str = 'mcap', segment_s: float = 5.0,
                 metadata: dict | None = None, clock: Callable[[], float] = time.monotonic,
                 background: bool = True) -> None:
        if not (isinstance(segment_s, (int, float)) and math.isfinite(segment_s)
                and segment_s > 0.0):
            raise WriterError(f'segment_s must be a finite time > 0 s, got {segment_s!r}')
        storage_plugin(storage)
        self.directory = Path(directory)
        self.storage = storage
        self.segment_s = float(segment_s)
        self._clock = clock
        self._lock = threading.Lock()
        self._bag: BagWriter | None = None
        self._opened = 0.0
        self._index = 0
        self._closed = False
        self.segments: list[Path] = []
        self.count = 0
        self.error = ''
        if self.directory.exists():
            if not self.directory.is_dir():
                raise WriterError(f'record directory {self.directory} is a file')
            if any(self.directory.iterdir()):
                raise WriterError(f'record directory {self.directory} is not empty; '
                                  'choose a new one (recordings are never overwritten)')
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise WriterError(f'cannot create record directory {self.directory}: '
                              f'{exc.strerror}') from None
        self.set_metadata(metadata or {})
        self._stop = threading.Event()
        self._finishing: queue.Queue = queue.Queue()
        self._background = background and storage != 'sqlite3'
        self._thread = None
        if self._background:
            self._thread = threading.Thread(target=self._watch, name='bag-segments',
                                            daemon=True)
            self._thread.start()
        ref = weakref.ref(self)
        self._atexit = lambda: ref() is not None and ref().close()
        atexit.register(self._atexit)

    # ------------------------------------------------------------------------------------
    def set_metadata(self, metadata: dict) -> None:
        """Replace the metadata; it applies to the segments opened from now on."""
        try:
            text = json.dumps(metadata, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise WriterError(f'recording metadata is not JSON-serialisable: {exc}') from None
        with self._lock:
            self.metadata = json.loads(text)
            self._meta_text = text
            _write_json_atomic(self.directory / SIDECAR, {
                'format': FORMAT, 'storage': self.storage, 'segment_s': self.segment_s,
                'metadata': self.metadata})

    def write(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """Record one message: CDR bytes as on the wire, stamped t_ns (ns)."""
        with self._lock:
            if self._closed:
                raise WriterError(f'recorder of {self.directory} is closed')
            now = self._clock()
            if self._bag is not None and now - self._opened >= self.segment_s:
                self._close_segment()
            if self._bag is None:
                self._open_segment(now)
            self._bag.write(topic, msgtype, t_ns, data)
            self.count += 1

    def rotate(self) -> None:
        """Close the open segment now if it has expired (the background thread calls this)."""
        with self._lock:
            if self._bag is not None and self._clock() - self._opened >= self.segment_s:
                self._close_segment()

    def close(self) -> None:
        """Close the open segment and wait until every segment is complete. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            bag, self._bag = self._bag, None
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        self._finish_pending()
        if bag is not None:
            self._finish(bag)
        atexit.unregister(self._atexit)
        if self.error:
            raise WriterError(self.error)

    def __enter__(self) -> 'SegmentedRecorder':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------
    def _open_segment(self, now: float) -> None:
        path = self.directory / f'seg_{self._index:05d}'
        self._bag = BagWriter(path, self.storage, {
            META_KEY: self._meta_text, SEGMENT_KEY: str(self._index), 'format': FORMAT})
        self._opened = now
        self._index += 1

    def _close_segment(self) -> None:
        """Detach the open segment (lock held); finish it now or in the background."""
        if self._bag is None:
            return
        bag, self._bag = self._bag, None
        if self._background:
            self._finishing.put(bag)
        else:
            self._finish(bag)

    def _finish(self, bag: BagWriter) -> None:
        try:
            bag.close()
        except WriterError as exc:  # kept for the owner: close() raises it
            self.error = self.error or str(exc)
            return
        self.segments.append(bag.path)

    def _finish_pending(self) -> None:
        while True:
            try:
                bag = self._finishing.get_nowait()
            except queue.Empty:
                return
            self._finish(bag)

    def _watch(self) -> None:
        period = min(0.25, self.segment_s / 4.0)
        while not self._stop.is_set():
            try:
                bag = self._finishing.get(timeout=period)
            except queue.Empty:
                self.rotate()
                continue
            self._finish(bag)
