"""MAVLink 2 signing: the key file, timestamps that never go backwards, and what is let through.

The signing itself (SHA-256 over key, frame and timestamp, the 6-byte signature, replay checks
per (link id, sysid, compid) stream) is pymavlink's own (``MAVLink.signing``, ``sign_packet``,
``check_signature``). This module supplies what pymavlink leaves to the application, as the
MAVLink signing spec (mavlink.io, "Message signing") asks:

* **The key**: 32 bytes in a file, written as 64 hex digits or as base64. An all-zero key is
  refused: ArduPilot treats it as "signing off" (libraries/GCS_MAVLink/GCS_Signing.cpp,
  ``load_signing_key``).
* **The timestamp**: 10 us units since 2015-01-01 00:00 UTC, and it must never go backwards,
  or receivers drop our frames as replays. A Raspberry Pi has no real-time clock, so the wall
  clock alone is not enough: the last timestamp is kept in a state file and, like ArduPilot
  (GCS_Signing.cpp loads its stored timestamp and goes on from there), start-up continues one
  minute past the stored value. While running, :meth:`Signer.refresh` moves the timestamp up to
  the wall clock (MAVProxy's signing module does the same every 10 s) and saves it now and then.
* **What is accepted unsigned**: only RADIO_STATUS and RADIO, which telemetry radios inject
  without signing; this is ArduPilot's own accept list (GCS_Signing.cpp, ``accept_list``).
  Everything else unsigned or wrongly signed (missions, commands, telemetry) is rejected by
  pymavlink and counted here by message type.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import logging
import os
import re
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from ..errors import ConfigError

log = logging.getLogger(__name__)

KEY_BYTES = 32
EPOCH_2015_UNIX_S = 1420070400  # 2015-01-01 00:00:00 UTC, the signing timestamp's epoch (s)
TIMESTAMP_UNITS_PER_S = 100_000  # the signing timestamp counts 10 us units
RESTART_MARGIN_S = 60.0  # start this far past the stored timestamp (s), as ArduPilot does
SAVE_INTERVAL_S = 30.0  # how often refresh() writes the timestamp file (s)
FINAL_SAVE_TIMEOUT_S = 1.0  # longest refresh(force_save=True) waits for the file write (s)
MAX_TIMESTAMP = (1 << 48) - 1  # the signature block's timestamp field is 48 bits

# MAVLink message ids accepted without a valid signature (ArduPilot's accept list).
MSG_ID_RADIO_STATUS = 109
MSG_ID_RADIO = 166
ACCEPT_UNSIGNED: frozenset[int] = frozenset({MSG_ID_RADIO_STATUS, MSG_ID_RADIO})

_HEX = re.compile(r"^[0-9a-fA-F]+$")


def _b64decode(text: str) -> bytes | None:
    """Standard or URL-safe base64, with or without padding; None when it is neither."""
    padded = text + "=" * (-len(text) % 4)
    for altchars in (None, b"-_"):
        try:
            return base64.b64decode(padded, altchars=altchars, validate=True)
        except (binascii.Error, ValueError):
            continue
    return None


def parse_key(text: str, source: str = "signing key") -> bytes:
    """The 32 key bytes from their text form: 64 hex digits, or base64 (padded or not).

    Raises
    ------
    ConfigError
        Naming ``source``, when the text is neither, decodes to another length, or is all zero.
    """
    compact = "".join(text.split())
    if not compact:
        raise ConfigError("the signing key file is empty", file=source)
    key: bytes | None = None
    if _HEX.match(compact) and len(compact) % 2 == 0:
        key = bytes.fromhex(compact)
        form = f"{len(compact)} hex digits"
    else:
        key = _b64decode(compact)
        form = "base64"
    if key is None:
        raise ConfigError(
            "a signing key is 32 bytes written as 64 hex digits or as base64; this is neither",
            file=source,
        )
    if len(key) != KEY_BYTES:
        raise ConfigError(
            f"a signing key is {KEY_BYTES} bytes; {form} give {len(key)}", file=source
        )
    if not any(key):
        raise ConfigError(
            "an all-zero signing key means 'signing off' to ArduPilot; make a random one "
            '(python3 -c "import secrets; print(secrets.token_hex(32))")',
            file=source,
        )
    return key


def load_key(path: str | os.PathLike[str]) -> bytes:
    """Read a key file (see :func:`parse_key`). Warns when others may read it."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read the signing key: {exc.strerror}", file=str(p)) from exc
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            "the signing key file is binary; write the 32 bytes as hex (xxd -p -c 64) or base64",
            file=str(p),
        ) from exc
    key = parse_key(text, source=str(p))
    with contextlib.suppress(OSError):
        if p.stat().st_mode & 0o004:
            log.warning("signing key %s is readable by every user; chmod 0640 it", p)
    return key


def timestamp_from_unix(unix_s: float) -> int:
    """The signing timestamp for a wall-clock time: 10 us units since 2015-01-01 UTC."""
    return max(0, int((unix_s - EPOCH_2015_UNIX_S) * TIMESTAMP_UNITS_PER_S))


class TimestampStore:
    """The last signing timestamp, kept in a small text file so it survives restarts.

    Writes go to a temporary file that replaces the old one, so a power cut leaves either the
    old or the new value, never a torn one. Read errors are treated as "no stored value".
    """

    def __init__(self, path: str | os.PathLike[str] | None) -> None:
        self.path = Path(path) if path is not None else None
        self.errors = 0

    def load(self) -> int | None:
        if self.path is None:
            return None
        try:
            value = int(self.path.read_text().strip())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            self.errors += 1
            log.warning(
                "signing timestamp file %s unreadable (%s); using the clock", self.path, exc
            )
            return None
        return value if 0 <= value <= MAX_TIMESTAMP else None

    def save(self, timestamp: int) -> bool:
        if self.path is None:
            return False
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            with open(tmp, "w") as f:
                f.write(f"{int(timestamp)}\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:
            self.errors += 1
            if self.errors == 1:
                log.warning("cannot save the signing timestamp to %s: %s", self.path, exc)
            return False
        return True


def _in_event_loop() -> bool:
    # No loop can run before asyncio is imported: looked up, not imported, so that usv-sitl
    # (which signs from threads) does not load asyncio for this alone (~0.02 s of CPU a start).
    asyncio = sys.modules.get("asyncio")
    if asyncio is None:
        return False
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return False
    return True


def initial_timestamp(stored: int | None, unix_s: float) -> int:
    """Where the signing timestamp starts: the wall clock, or a minute past the stored value.

    Whichever is later, so a board that booted with its clock far in the past (no RTC, no
    network time yet) still never repeats a timestamp it already used.
    """
    now = timestamp_from_unix(unix_s)
    if stored is None:
        return now
    return min(MAX_TIMESTAMP, max(now, stored + int(RESTART_MARGIN_S * TIMESTAMP_UNITS_PER_S)))


def guard_stream_timestamps(mav: Any) -> None:
    """Keep a frame that fails its signature from moving the replay table.

    pymavlink's ``check_signature`` records a frame's timestamp for its (link id, sysid,
    compid) stream *before* it compares the signature. Anyone on the link could then send one
    frame with the vehicle's ids, a bad signature and the largest timestamp, and every genuine
    frame after it would be refused as a replay: the vehicle silenced without the key. (The C
    library checks the signature first: mavlink_helpers.h, ``mavlink_signature_check``.) This
    wraps the instance's own ``check_signature`` and puts the table back when it says no.
    """
    if getattr(mav, "_usv_guarded", False):
        return
    original = mav.check_signature

    def check_signature(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        streams = mav.signing.stream_timestamps
        key = (msgbuf[-13], src_system, src_component)
        before = streams.get(key)
        ok = bool(original(msgbuf, src_system, src_component))
        if not ok:
            if before is None:
                streams.pop(key, None)
            else:
                streams[key] = before
        return ok

    mav.check_signature = check_signature
    mav._usv_guarded = True


class Signer:
    """The signing settings of one process: key, link id, timestamp and what was rejected.

    Parameters
    ----------
    key
        The 32-byte secret key.
    link_id
        Our MAVLink link id (0-255), part of each signature's stream identity.
    store
        Where the timestamp is kept between runs (None: nowhere, the clock alone).
    wall_clock
        Unix time in s; injectable for tests.

    Attributes
    ----------
    rejected
        Messages refused for a missing or bad signature, by message id.
    """

    def __init__(
        self,
        key: bytes,
        link_id: int = 0,
        store: TimestampStore | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        if len(key) != KEY_BYTES:
            raise ConfigError(f"a signing key must be {KEY_BYTES} bytes")
        if not 0 <= link_id <= 255:
            raise ConfigError(f"signing link_id {link_id} is not in 0..255")
        self.key = bytes(key)
        self.link_id = link_id
        self.store = store or TimestampStore(None)
        self.wall_clock = wall_clock
        self.timestamp = initial_timestamp(self.store.load(), wall_clock())
        self.rejected: Counter[int] = Counter()
        # One replay table for every parser of the process, as ArduPilot shares its
        # signing_streams between channels "to prevent inter-channel replay attacks".
        self.streams: dict[tuple[int, int, int], int] = {}
        self._last_save_wall: float | None = None
        # File writes (write + fsync, which can take long on an SD card) run in a thread; one
        # at a time, under this lock, so two never share the temporary file.
        self._save_lock = threading.Lock()
        self._saver: threading.Thread | None = None
        self.saves_skipped = 0  # periodic saves not started: the previous one still running

    def _save(self, timestamp: int) -> None:
        with self._save_lock:
            self.store.save(timestamp)

    def _start_save(self, timestamp: int) -> threading.Thread:
        # a daemon thread, not the loop's executor: a write stuck in fsync must not hold up
        # the interpreter's exit (executor threads are joined at exit, without a bound)
        thread = threading.Thread(
            target=self._save, args=(timestamp,), name="signing-timestamp-save", daemon=True
        )
        thread.start()
        return thread

    def allow_unsigned(self, mav: Any, msg_id: int) -> bool:
        """pymavlink's ``allow_unsigned_callback``: RADIO_STATUS and RADIO only; counts the rest."""
        if msg_id in ACCEPT_UNSIGNED:
            return True
        self.rejected[msg_id] += 1
        return False

    def apply(self, mav: Any, sign_outgoing: bool = True) -> None:
        """Enable signing on a pymavlink ``MAVLink`` object (a sender or a parser)."""
        mav.signing.secret_key = self.key
        mav.signing.link_id = self.link_id
        mav.signing.sign_outgoing = sign_outgoing
        mav.signing.allow_unsigned_callback = self.allow_unsigned
        mav.signing.timestamp = max(int(mav.signing.timestamp), self.timestamp)
        mav.signing.stream_timestamps = self.streams
        guard_stream_timestamps(mav)

    def refresh(self, mavs: Iterable[Any], force_save: bool = False) -> int:
        """Bring every ``MAVLink`` object's timestamp up to the latest known time; maybe save.

        The latest known time is the largest of: our own, each object's (pymavlink increments it
        per signed frame and raises it to timestamps it accepts), and the wall clock. Call it
        about once a second (from the heartbeat) and once more at shutdown with
        ``force_save=True``. Returns the timestamp.

        Inside a running event loop the periodic save (a write and an fsync) happens in a
        thread, so the loop never waits on the disk; outside one it is done in place. The
        forced save is synchronous but bounded: it waits at most ``FINAL_SAVE_TIMEOUT_S``.
        """
        mav_list = [m for m in mavs if m is not None]
        wall = self.wall_clock()
        ts = max(
            [self.timestamp, timestamp_from_unix(wall)]
            + [int(m.signing.timestamp) for m in mav_list]
        )
        ts = min(ts, MAX_TIMESTAMP)
        self.timestamp = ts
        for m in mav_list:
            if m.signing.secret_key is not None:
                m.signing.timestamp = max(int(m.signing.timestamp), ts)
        due = self._last_save_wall is None or abs(wall - self._last_save_wall) >= SAVE_INTERVAL_S
        # The stored value only has to bound what we used; it is read back plus a minute.
        if force_save:
            thread = self._start_save(ts)
            thread.join(FINAL_SAVE_TIMEOUT_S)
            if thread.is_alive():
                log.warning(
                    "saving the signing timestamp took over %g s; not waiting for it",
                    FINAL_SAVE_TIMEOUT_S,
                )
            self._last_save_wall = wall
        elif due:
            if not _in_event_loop():
                self._save(ts)
            elif self._saver is not None and self._saver.is_alive():
                self.saves_skipped += 1  # the last write is still going: try again next call
                return ts
            else:
                self._saver = self._start_save(ts)
            self._last_save_wall = wall
        return ts

    def rejected_by_name(self) -> dict[str, int]:
        """``rejected`` keyed by message name (``MSG<id>`` for ids the dialect lacks)."""
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        out: dict[str, int] = {}
        for msg_id, n in sorted(self.rejected.items()):
            cls = mavlink2.mavlink_map.get(msg_id)
            name = cls.msgname if cls is not None else f"MSG{msg_id}"
            out[name] = out.get(name, 0) + n
        return out


def frame_source(frame: bytes | bytearray) -> tuple[int, bool] | None:
    """(sysid, signed?) of a raw MAVLink 2 frame, e.g. the bytes of a rejected BAD_DATA."""
    if len(frame) < 10 or frame[0] != 0xFD:
        return None
    return int(frame[5]), bool(frame[2] & 0x01)


class SignatureMonitor:
    """Tells a wrong key from a quiet link at start-up, so that a mismatch fails loudly.

    Feed it every message the link parsed (:meth:`observe`, BAD_DATA included). Only the
    autopilot's HEARTBEAT counts (message id 0 from component 1, once a second): after
    ``threshold`` of them failed the signature check, with none verified, :meth:`problem` says
    why: the vehicle signs with another key, or does not sign at all. Once one autopilot
    heartbeat has verified, start-up is over and it never complains again, so a stranger sending
    badly signed frames later cannot stop the service.

    Parameters
    ----------
    key_file
        Named in the message, so the operator knows what to fix.
    threshold
        Rejected autopilot heartbeats from one system, with none accepted, that make it a
        mismatch.
    """

    AUTOPILOT_COMPONENT = 1  # MAV_COMP_ID_AUTOPILOT1
    HEARTBEAT_ID = 0

    def __init__(self, key_file: str = "the signing key file", threshold: int = 3) -> None:
        self.key_file = key_file
        self.threshold = threshold
        self.bad_signature: Counter[int] = Counter()
        self.unsigned: Counter[int] = Counter()
        self.good: Counter[int] = Counter()
        self.vehicle_heard = False

    def observe(self, msg: Any) -> None:
        """One parsed message: a signature reject (BAD_DATA) or an accepted message."""
        if msg.get_type() == "BAD_DATA":
            if "signature" in str(getattr(msg, "reason", "")).lower():
                self.rejected(bytes(msg.data))
            return
        self.accepted(msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type())

    def rejected(self, frame: bytes | bytearray) -> None:
        """A raw frame refused for its signature (the bytes of the BAD_DATA)."""
        src = frame_source(frame)
        if src is None or len(frame) < 10:
            return
        msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        if msg_id != self.HEARTBEAT_ID or frame[6] != self.AUTOPILOT_COMPONENT:
            return
        sysid, signed = src
        (self.bad_signature if signed else self.unsigned)[sysid] += 1

    def accepted(self, sysid: int, compid: int | None = None, msg_type: str | None = None) -> None:
        """A message that passed (signed with our key, or on the unsigned accept list)."""
        self.good[sysid] += 1
        if msg_type == "HEARTBEAT" and compid == self.AUTOPILOT_COMPONENT:
            self.vehicle_heard = True

    def problem(self, sysid: int | None = None) -> str | None:
        """Why system ``sysid`` (None: any) cannot be heard, or None while nothing is wrong."""
        if self.vehicle_heard:
            return None
        systems = (
            [sysid] if sysid is not None else sorted(set(self.bad_signature) | set(self.unsigned))
        )
        for s in systems:
            if self.good[s]:
                continue
            bad, plain = self.bad_signature[s], self.unsigned[s]
            if bad >= self.threshold:
                return (
                    f"MAVLink signing: {bad} heartbeats from system {s} carry a signature that "
                    f"does not verify with the key in {self.key_file}, and none verified: the "
                    "key does not match the vehicle's"
                )
            if plain >= self.threshold:
                return (
                    f"MAVLink signing: {plain} unsigned heartbeats from system {s} and no signed "
                    "one: the vehicle does not sign; set up signing on the autopilot, or remove "
                    "'signing' from the config"
                )
        return None


def frame_message_name(frame: bytes | bytearray) -> str:
    """The message name of a raw MAVLink 1 or 2 frame (``MSG<id>`` when unknown), for counts."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    if len(frame) >= 10 and frame[0] == 0xFD:
        msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    elif len(frame) >= 6 and frame[0] == 0xFE:
        msg_id = frame[5]
    else:
        return "unparsable frame"
    cls = mavlink2.mavlink_map.get(msg_id)
    return cls.msgname if cls is not None else f"MSG{msg_id}"
