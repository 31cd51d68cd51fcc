"""Vehicle STATUSTEXT chunks joined into whole messages (MAVLink 2's ``id``/``chunk_seq``). Pure.

A STATUSTEXT carries at most 50 characters. MAVLink 2 adds two fields (common.xml, STATUSTEXT):

* ``id``: "Unique (opaque) identifier for this statustext message. May be used to reassemble a
  logical long-statustext message from a sequence of chunks. A value of zero indicates this is
  the only chunk in the sequence and the message can be emitted immediately."
* ``chunk_seq``: "This chunk's sequence number; indexing is from zero. Any null character in
  the text field is taken to mean this was the last chunk."

pymavlink cuts the text at its first null, so a chunk shorter than 50 characters had one and is
the last. A text whose length is a multiple of 50 has no such chunk: its chunks are emitted when
``STALE_S`` has passed since the last one (:meth:`StatusTextJoiner.flush`), or when the sender
starts another message. A chunk seen twice (a duplicated frame) counts once; a missing chunk
shows as ``[...]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

CHUNK_CHARS = 50  # characters in one STATUSTEXT's text field
STALE_S = 1.0  # an unfinished message is emitted this long after its last chunk (s)
MAX_PENDING = 16  # unfinished messages held at once (the oldest is emitted beyond it)


@dataclass(frozen=True)
class StatusText:
    """One whole vehicle message."""

    severity: int
    text: str
    complete: bool = True  # False: emitted without its last chunk (stale or superseded)


@dataclass
class _Partial:
    severity: int
    t_last: float
    chunks: dict[int, str] = field(default_factory=dict)
    last_seq: int | None = None  # the chunk_seq of the final chunk, once seen

    def text(self) -> str:
        top = max(self.chunks) if self.last_seq is None else self.last_seq
        return "".join(self.chunks.get(i, "[...]") for i in range(top + 1))

    def done(self) -> bool:
        return self.last_seq is not None and all(i in self.chunks for i in range(self.last_seq))


class StatusTextJoiner:
    """Collects chunks by (sender, id) and returns each message once it is whole."""

    def __init__(self, stale_s: float = STALE_S) -> None:
        self.stale_s = stale_s
        self._partial: dict[tuple[int, int, int], _Partial] = {}

    def add(
        self, sender: tuple[int, int], severity: int, text: str, msg_id: int, seq: int, t: float
    ) -> list[StatusText]:
        """One STATUSTEXT; the messages it completes (and any it made stale), in order."""
        out = self.flush(t)
        if msg_id == 0:
            out.append(StatusText(severity, text))
            return out
        key = (*sender, msg_id)
        for other in [k for k in self._partial if k[:2] == sender and k != key]:
            # the sender has moved on to another message: the earlier one will not be finished
            out.append(self._emit(other, complete=False))
        part = self._partial.setdefault(key, _Partial(severity, t))
        part.t_last = t
        part.chunks.setdefault(seq, text)
        if len(text) < CHUNK_CHARS:
            part.last_seq = seq
        if part.done():
            out.append(self._emit(key, complete=True))
        elif len(self._partial) > MAX_PENDING:
            oldest = min(self._partial, key=lambda k: self._partial[k].t_last)
            out.append(self._emit(oldest, complete=False))
        return out

    def flush(self, now: float | None = None) -> list[StatusText]:
        """Emit unfinished messages whose last chunk is older than ``stale_s`` (all: now None)."""
        if not self._partial:  # the usual case, at every tick
            return []
        keys = [
            k for k, p in self._partial.items() if now is None or now - p.t_last >= self.stale_s
        ]
        return [self._emit(k, complete=False) for k in keys]

    def _emit(self, key: tuple[int, int, int], complete: bool) -> StatusText:
        part = self._partial.pop(key)
        return StatusText(part.severity, part.text(), complete)
