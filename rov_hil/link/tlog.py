"""Flight logs (.tlog): the two-way writer, and a reader for logs from anywhere.

A .tlog is the format MAVProxy and QGroundControl write: records of an 8-byte big-endian
wall-clock timestamp [us] followed by one raw MAVLink 1 or 2 frame. Logs from the world are
messy, and the reader tells apart what it meets (TlogReading):

- messages, decoded with the ardupilotmega dialect (common and ArduPilot's messages);
- whole frames it cannot decode, each skipped as one: a message id the dialect does not know
  (another dialect's message), or a checksum that does not match the dialect's definition
  (a frame corrupted before it was logged, or one built from other definitions, as some
  companion-computer components send). A frame is whole when the next record starts right
  behind it;
- damage: bytes that are not records (garbage between records, a torn record), skipped up
  to the next valid record;
- a cut last record (the writer stopped in the middle of one).

Only the last two are damage to the log itself.
"""

from __future__ import annotations

import os
import struct
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import BinaryIO

from rov_hil.link.frame_codec import (
    MAGIC_V1,
    MAGIC_V2,
    Codec,
    FrameParser,
    frame_header,
    frame_length,
    message_name_of,
)
from rov_hil.telemetry import Frame

_MAGICS = (MAGIC_V1, MAGIC_V2)
_HEAD = 8 + 3  # a record's timestamp and enough of its frame to know the frame's length
# Consecutive records of one log are stamped within this of each other; a "record" found
# while resynchronising whose stamp is further from the last good one is taken for garbage.
MAX_STAMP_JUMP_USEC = 24 * 3600 * 10**6


class TlogWriter:
    """Two-way .tlog: 8-byte big-endian wall-clock microseconds + one raw frame, per record.

    Each record goes to the OS at once (unbuffered file), so a crash or kill -9 loses at most
    the record being written; the reader stops cleanly at a torn last record. write_many()
    hands a batch (the frames of one read) to the OS in one system call: one call per frame
    would make a busy reader give up Python's GIL, and wait to get it back, once per frame.

    The file is made by the first record, never empty. held=True keeps the records in memory
    until begin() (a run begins its log when the vehicle answers: one refused before that
    leaves no file; the held records are the seconds of the connection, and past HELD_MAX_BYTES
    the log begins by itself: that much traffic is a flight worth keeping). replace=True: the
    first write replaces an existing file whole, by a rename, instead of appending to it.
    """

    HELD_MAX_BYTES = 16 * 1024 * 1024

    def __init__(self, path: str | Path, *, held: bool = False, replace: bool = False) -> None:
        self.path = Path(path)
        self.records = 0
        self._replace = replace
        self._held: list[bytes] | None = [] if held else None
        self._held_bytes = 0
        self._file: BinaryIO | None = None

    @property
    def begun(self) -> bool:
        """Whether records go to the file (held ones are dropped at close())."""
        return self._held is None

    def begin(self) -> None:
        """Write what was held, and every record from now on as it comes."""
        if self._held is None:
            return
        held, self._held = b"".join(self._held), None
        if held:
            self._put(held)

    def _open(self, first: bytes) -> BinaryIO:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not (self._replace and self.path.exists()):
            f = open(self.path, "ab", buffering=0)
            _write_all(f, first)
            return f
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.", suffix=".partial.tlog")
        f = os.fdopen(fd, "ab", buffering=0)
        _write_all(f, first)
        os.chmod(tmp, self.path.stat().st_mode & 0o7777)
        os.replace(tmp, self.path)  # the open file is the log now, under its name
        return f

    def _put(self, data: bytes) -> None:
        if self._held is not None:
            self._held.append(data)
            self._held_bytes += len(data)
            if self._held_bytes > self.HELD_MAX_BYTES:
                self.begin()
        elif self._file is None:
            self._file = self._open(data)
        else:
            _write_all(self._file, data)

    def write(self, raw: bytes, t_usec: int | None = None) -> None:
        """Append one frame stamped with wall-clock time (now unless given)."""
        if t_usec is None:
            t_usec = time.time_ns() // 1000
        self._put(struct.pack(">Q", t_usec) + raw)
        self.records += 1

    def write_many(self, raws, t_usec: int | None = None) -> None:
        """Append frames that arrived together, all stamped t_usec (now unless given)."""
        if not raws:
            return
        if t_usec is None:
            t_usec = time.time_ns() // 1000
        stamp = struct.pack(">Q", t_usec)
        self._put(b"".join(stamp + raw for raw in raws))
        self.records += len(raws)

    def close(self) -> None:
        if self._file is not None and not self._file.closed:
            os.fsync(self._file.fileno())
            self._file.close()
        if self._held is not None:
            self._held = []  # never begun: the records were the connection's, and go

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _write_all(f: BinaryIO, data: bytes) -> None:
    view = memoryview(data)
    while view:  # an unbuffered file may take less than all (a full disk raises)
        n = f.write(view)
        view = view[n:]


@dataclass(frozen=True)
class TlogEntry:
    t_wall_usec: int
    frame: Frame


def _senders(counts: Counter) -> str:
    """'CAMERA_INFORMATION x3 from 1/100, id 50001 x2 from 1/1' for (msgid, sys, comp) counts."""
    parts = []
    for (msgid, sysid, compid), k in sorted(counts.items()):
        parts.append(f"{message_name_of(msgid) or f'id {msgid}'} x{k} from {sysid}/{compid}")
    return ", ".join(parts)


@dataclass
class TlogReading:
    """What read_tlog found in one log: what it read, what it skipped whole, and damage."""

    messages: int = 0
    mavlink1: int = 0  # of the messages, how many came in MAVLink 1 frames
    by_source: Counter = field(default_factory=Counter)  # (system, component) -> messages
    first_wall_usec: int | None = None
    last_wall_usec: int | None = None
    unknown: Counter = field(default_factory=Counter)  # (msgid, system, component) -> frames
    bad_crc: Counter = field(default_factory=Counter)  # (msgid, system, component) -> frames
    damaged_bytes: int = 0
    damaged_places: int = 0
    first_bad_offset: int | None = None
    truncated_at: int | None = None  # where a cut last record starts

    @property
    def clean(self) -> bool:
        """No damage: every byte belonged to a whole record (skipped frames are not damage)."""
        return self.damaged_places == 0 and self.truncated_at is None

    @property
    def wall_span_s(self) -> float:
        if self.first_wall_usec is None or self.last_wall_usec is None:
            return 0.0
        return (self.last_wall_usec - self.first_wall_usec) / 1e6

    def summary(self) -> str:
        """The damage in one line ('log intact' when there is none)."""
        if self.clean:
            return "log intact"
        parts = []
        if self.damaged_places:
            parts.append(f"{self.damaged_bytes} damaged byte(s) in {self.damaged_places} place(s), "
                         f"first at byte {self.first_bad_offset}, read around")
        if self.truncated_at is not None:
            parts.append(f"truncated at byte {self.truncated_at}")
        return "; ".join(parts)

    def read_line(self) -> str:
        """What was read, in one line: messages, senders, time span (by the record stamps)."""
        if not self.messages:
            return "no messages"
        v1 = f", {self.mavlink1} of them MAVLink 1" if self.mavlink1 else ""
        start = datetime.fromtimestamp(self.first_wall_usec / 1e6, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
        return (f"{self.messages} messages{v1} from {len(self.by_source)} sender(s), "
                f"{self.wall_span_s:.1f} s from {start}")

    def skipped_lines(self) -> list[str]:
        """One line per kind of whole frame that was skipped (empty when none was)."""
        out = []
        if self.unknown:
            out.append(f"{sum(self.unknown.values())} frame(s) of messages the ardupilotmega dialect does not "
                       f"know, skipped whole: {_senders(self.unknown)}")
        if self.bad_crc:
            out.append(f"{sum(self.bad_crc.values())} frame(s) whose checksum does not match their definition "
                       f"(corrupted before they were logged, or built from other message definitions), "
                       f"skipped whole: {_senders(self.bad_crc)}")
        return out

    def _message(self, frame: Frame, t_usec: int) -> None:
        self.messages += 1
        self.mavlink1 += frame.raw[0] == MAGIC_V1
        self.by_source[(frame.src_system, frame.src_component)] += 1
        if self.first_wall_usec is None:
            self.first_wall_usec = t_usec
        self.last_wall_usec = t_usec

    def _damage(self, offset: int, size: int) -> None:
        self.damaged_places += 1
        self.damaged_bytes += size
        if self.first_bad_offset is None:
            self.first_bad_offset = offset


def _stamp(data: bytes, pos: int) -> int:
    return struct.unpack_from(">Q", data, pos)[0]


def _record_at(data: bytes, pos: int) -> bytes | None:
    """The frame bytes of a record starting at pos, if a magic byte and a length are there
    and the frame fits in the data."""
    start = pos + 8
    if start + 3 > len(data) or data[start] not in _MAGICS:
        return None
    end = start + frame_length(data, start)
    return data[start:end] if end <= len(data) else None


def read_tlog(path: str | Path, reading: TlogReading | None = None) -> Iterator[TlogEntry]:
    """Yield every message of a .tlog in order; what was read, skipped whole or damaged is
    noted in `reading` (see the module's notes)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such flight log") from None
    reading = reading if reading is not None else TlogReading()
    parser = FrameParser(Codec(0, 0))
    pos, n = 0, len(data)
    last_t: int | None = None
    while pos < n:
        if n - pos < _HEAD:
            reading.truncated_at = pos
            return
        raw = _record_at(data, pos)
        if raw is not None:
            t = _stamp(data, pos)
            end = pos + 8 + len(raw)
            frame = parser.decode_frame(raw)
            if frame is not None:
                reading._message(frame, t)
                last_t = t
                yield TlogEntry(t, frame)
                pos = end
                continue
            if _whole(data, end, t):
                msgid, _, sysid, compid = frame_header(raw)
                kind = reading.unknown if message_name_of(msgid) is None else reading.bad_crc
                kind[(msgid, sysid, compid)] += 1
                pos = end
                continue
        nxt = _resync(data, pos + 1, parser, last_t)
        if nxt is None and raw is None and data[pos + 8] in _MAGICS:
            reading.truncated_at = pos  # a record whose frame runs past the end: the last one, cut
            return
        reading._damage(pos, (nxt if nxt is not None else n) - pos)
        if nxt is None:
            return
        pos = nxt


def _whole(data: bytes, end: int, t_usec: int) -> bool:
    """Whether a frame ending at `end` is followed by the end of the log (or a cut last record)
    or by the start of another record (a magic byte behind a stamp near this one's)."""
    if len(data) - end < _HEAD:
        return True  # the end of the log, or a cut last record behind it
    if data[end + 8] not in _MAGICS:
        return False
    return abs(_stamp(data, end) - t_usec) <= MAX_STAMP_JUMP_USEC


def _resync(data: bytes, pos: int, parser: FrameParser, last_t: int | None) -> int | None:
    """Offset of the next record at or after pos whose frame decodes (and, after a good
    record, whose stamp is near that one's), or None."""
    n = len(data)
    next_at = dict.fromkeys(_MAGICS, -1)  # the next offset of each magic byte (n: none)
    while pos + 8 < n:
        for magic, at in next_at.items():
            if at < pos + 8:
                found = data.find(magic, pos + 8)
                next_at[magic] = found if found >= 0 else n
        rec = min(next_at.values()) - 8
        if rec + 8 >= n:
            return None
        raw = _record_at(data, rec)
        if raw is not None and (last_t is None or abs(_stamp(data, rec) - last_t) <= MAX_STAMP_JUMP_USEC):
            if parser.is_valid(raw):
                return rec
        pos = rec + 1
    return None
