"""Optional flight log: one JSON line per sample of the vehicle's snapshot.

Written to ``<log-dir>/vehicle-<sysid>.jsonl``; the first line is a header (``{"event":
"start", ...}``), then samples ``{"t": swarm s, "mode", "armed", "pos": ENU m, "vel": ENU m/s,
"att": roll/pitch/yaw rad, "ref": ENU m | null, "motors": 0..1, "failed": [bool]}``, and events
(``{"t", "event": text, "severity"}``). Lines go to a buffered file, flushed at least every ``FLUSH_PERIOD_S`` wall seconds
and on close, so a stopped process keeps everything it recorded (a SIGKILLed one all but
the last second).

A host fault never stops the vehicle: when the log cannot be opened or written (ENOSPC,
EIO, EFBIG, EROFS, a closed file, ...) the recorder logs one warning, calls its
``on_failure(reason)`` once (the vehicle turns it into a STATUSTEXT) and stops writing.
:class:`GuardedStream` does the same for the process's stderr log.
"""
from __future__ import annotations

import asyncio
import contextlib
import errno
import json
import logging
import sys
import time
from pathlib import Path
from typing import IO, Callable

from swarm_sitl.common.vehicle_api import Event, VehicleSnapshot

log = logging.getLogger(__name__)

FLUSH_PERIOD_S = 1.0         # wall seconds between flushes of the flight log
#: What a failed write raises: OSError (ENOSPC, EIO, EFBIG, EROFS, EBADF, ...) or
#: ValueError (the file was closed under us).
WRITE_ERRORS = (OSError, ValueError)


def describe_failure(exc: BaseException) -> str:
    """Short, STATUSTEXT-sized: "ENOSPC No space left on device", or the error's text."""
    if isinstance(exc, OSError) and exc.errno in errno.errorcode:
        return f"{errno.errorcode[exc.errno]} {exc.strerror or ''}".strip()
    return str(exc) or type(exc).__name__


def log_path(log_dir: str | Path, sysid: int) -> Path:
    return Path(log_dir) / f"vehicle-{sysid}.jsonl"


def read_flight_log(log_dir: str | Path, sysid: int) -> tuple[list[dict], list[dict]]:
    """(samples, events) of vehicle ``sysid``'s log in ``log_dir``, in file order. A missing
    file gives two empty lists; a line that is not JSON (a writer SIGKILLed mid-line) is
    skipped."""
    path = log_path(log_dir, sysid)
    if not path.exists():
        return [], []
    samples, events = [], []
    for line in path.read_text().splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if "pos" in record:
            samples.append(record)
        elif "event" in record and "t" in record:
            events.append(record)
    return samples, events


def _r(values, digits: int = 4) -> list[float]:
    return [round(float(v), digits) for v in values]


class FlightRecorder:
    """Context manager writing snapshots at most every ``period_s`` swarm seconds.

    ``failure``: None while writing, else why it stopped (``describe_failure``)."""

    def __init__(self, log_dir: str | Path, sysid: int, period_s: float = 0.1, *,
                 on_failure: Callable[[str], None] | None = None, **header) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        self.path = log_path(log_dir, sysid)
        self.period_s = float(period_s)
        self.on_failure = on_failure
        self._header = {"event": "start", "sysid": sysid, **header}
        self._next_s = float("-inf")
        self._file: IO[str] | None = None
        self._flushed_at = time.monotonic()
        self.samples = 0
        self.failure: str | None = None

    def __enter__(self) -> "FlightRecorder":
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.path.open("w", encoding="utf-8", buffering=64 * 1024)
        except WRITE_ERRORS as exc:
            self._fail(exc)
        self._write(self._header)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._file is not None:
            try:
                self._file.flush()
            except WRITE_ERRORS as exc:
                self._fail(exc)
            self._close_quietly()

    def _close_quietly(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            try:
                file.close()              # flushes again: may fail the same way
            except WRITE_ERRORS:
                pass

    def _fail(self, exc: BaseException) -> None:
        """Stop writing for good; warn once (log and ``on_failure``)."""
        self._close_quietly()
        if self.failure is not None:
            return
        self.failure = describe_failure(exc)
        log.warning("flight log %s: %s; the vehicle flies on without it", self.path, self.failure)
        if self.on_failure is not None:
            self.on_failure(self.failure)

    def _write(self, obj: dict) -> None:
        if self._file is None:
            return
        try:
            self._file.write(json.dumps(obj, separators=(",", ":")) + "\n")
            now = time.monotonic()
            if now - self._flushed_at >= FLUSH_PERIOD_S:
                self._flushed_at = now
                self._file.flush()
        except WRITE_ERRORS as exc:
            self._fail(exc)

    def sample(self, snap: VehicleSnapshot) -> None:
        """Record ``snap`` if ``period_s`` has passed since the last sample."""
        if snap.time_s < self._next_s or self._file is None:
            return
        self._next_s = snap.time_s + self.period_s
        self.samples += 1
        row = {
            "t": round(snap.time_s, 4), "mode": snap.mode.value, "armed": snap.armed,
            "pos": _r(snap.position_m), "vel": _r(snap.velocity_mps), "att": _r(snap.attitude_rad),
            "ref": None if snap.position_target_m is None else _r(snap.position_target_m),
            "motors": _r(snap.motor_outputs, 3), "failed": list(snap.motor_failed),
        }
        truth = snap.extra.get("true_position_m")
        if truth is not None:          # location errors on: "pos" stays the truth
            row.update(pos=_r(truth), est=row["pos"], sigma=snap.extra.get("position_sigma_m"))
        self._write(row)

    def event(self, t: float, event: Event) -> None:
        self._write({"t": round(t, 4), "event": event.text, "severity": event.severity.name})


class GuardedStream:
    """A text stream (the process's stderr) whose first failed write is reported once
    through ``on_failure(reason)`` and after which writes are dropped, so a full log disk
    can never raise out of a print, a log record or a traceback."""

    def __init__(self, stream, on_failure: Callable[[str], None] | None = None) -> None:
        self._stream = stream
        self.on_failure = on_failure
        self.failure: str | None = None

    def write(self, text: str) -> int:
        if self.failure is None:
            try:
                return self._stream.write(text)
            except WRITE_ERRORS as exc:
                self._fail(exc)
        return len(text)

    def flush(self) -> None:
        if self.failure is None:
            try:
                self._stream.flush()
            except WRITE_ERRORS as exc:
                self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        self.failure = describe_failure(exc)
        if self.on_failure is not None:
            self.on_failure(self.failure)

    def __getattr__(self, name: str):              # fileno, isatty, encoding, ...
        return getattr(self._stream, name)


def guard_stderr() -> GuardedStream:
    """Wrap ``sys.stderr`` in a :class:`GuardedStream` (once); returns it."""
    if not isinstance(sys.stderr, GuardedStream):
        sys.stderr = GuardedStream(sys.stderr)
    return sys.stderr


def report_stderr_failures(loop: asyncio.AbstractEventLoop, say: Callable[[str], None]) -> None:
    """Call ``say(reason)`` in ``loop`` once the guarded stderr fails (at once if it already
    has); a failure in another thread (the bus's) is handed over with call_soon_threadsafe."""
    stream = sys.stderr
    if not isinstance(stream, GuardedStream):
        return

    def on_failure(why: str) -> None:
        with contextlib.suppress(RuntimeError):          # the loop has closed
            loop.call_soon_threadsafe(say, why)

    stream.on_failure = on_failure
    if stream.failure is not None:
        say(stream.failure)
