"""All of usv-companion's exceptions, each a subclass of a builtin.

Messages say what was wrong and, where it helps, what to do next. Errors that come from a file
carry its name and, when known, the line and column, and format as ``FILE:LINE:COL: message``.
"""

from __future__ import annotations


class UsvError(Exception):
    """Base class of every error raised on purpose by usv-companion."""


class SourceError(UsvError, ValueError):
    """A problem in a file the user wrote, located by file, line and column (1-based)."""

    def __init__(
        self,
        message: str,
        file: str | None = None,
        line: int | None = None,
        col: int | None = None,
    ) -> None:
        self.message = message
        self.file = file
        self.line = line
        self.col = col
        super().__init__(self.format())

    def format(self) -> str:
        where = [p for p in (self.file, self.line, self.col) if p is not None]
        if not where:
            return self.message
        return ":".join(str(p) for p in where) + ": " + self.message


class VesselError(SourceError):
    """An invalid vessel profile (unknown name, bad field, non-physical values)."""


class MissionError(SourceError):
    """An invalid mission file or mission content."""


class ConfigError(SourceError):
    """An invalid daemon configuration file or command-line setting."""


class IdentifyError(UsvError, ValueError):
    """The identification cannot fit the log: too short, no scale fixed, non-physical fit."""


class PathError(UsvError, ValueError):
    """A geometrically degenerate or impossible path (zero length, corner too tight, ...)."""


class ExpressionError(UsvError, ValueError):
    """A parametric-curve expression that does not parse or evaluate.

    ``pos`` is the 0-based character offset of the offending token in the expression text.
    """

    def __init__(self, message: str, pos: int | None = None, text: str | None = None) -> None:
        self.message = message
        self.pos = pos
        self.text = text
        detail = message if pos is None else f"{message} (at character {pos + 1})"
        super().__init__(detail)


class LinkError(UsvError, ConnectionError):
    """A MAVLink link that cannot be opened or that failed."""


class ProtocolError(UsvError, RuntimeError):
    """A MAVLink protocol exchange that failed (timeout, NAK, unexpected answer)."""


class MissionErrors(MissionError):
    """Every problem found in one mission file, in file order; ``errors`` holds them.

    ``str()`` gives one ``FILE:LINE:COL: message`` line per problem; the attributes of the
    first problem (``message``, ``line``, ...) are those of the exception itself.
    """

    def __init__(self, errors: list[MissionError] | tuple[MissionError, ...]) -> None:
        self.errors = tuple(errors)
        first = self.errors[0]
        super().__init__(first.message, first.file, first.line, first.col)

    def format(self) -> str:
        return "\n".join(e.format() for e in self.errors)


class OutputPathError(UsvError, FileNotFoundError):
    """An output file (plot, log, report) that could not be written where it was asked for.

    Raised before a run starts, so that a long run never ends in a traceback about its outputs.
    """


class MissingDependencyError(UsvError, ImportError):
    """An optional dependency (matplotlib for plots) that a requested feature needs."""


class StopSignal(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP received by a command that cleans up before it exits (demo).

    A KeyboardInterrupt, so that it unwinds every ``with`` and ``finally`` like Ctrl-C does.
    """

    def __init__(self, signum: int) -> None:
        import signal

        super().__init__(signal.Signals(signum).name)
        self.signum = signum
