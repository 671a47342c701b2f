"""Exception hierarchy. The CLI turns each into a one-line message and exit code 1.

Every error that comes from bad input names the file (and line, where there is one) so a
user can find and fix the problem without reading a traceback.
"""

from __future__ import annotations

from pathlib import Path


class PgnssError(Exception):
    """Base class of every error pgnss_graph raises on purpose."""

    exit_code = 1


class InputFileError(PgnssError):
    """A file that is missing, unreadable or malformed.

    Parameters
    ----------
    path : file concerned
    message : what is wrong
    line : 1-based line number where the problem was found, if known
    """

    def __init__(self, path: str | Path, message: str, line: int | None = None) -> None:
        self.path = Path(path)
        self.line = line
        self.message = message
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        super().__init__(f"{where}: {message}")


class OutputError(PgnssError):
    """An output file or folder that cannot be written (read-only folder, a file where a folder
    must be, a folder where a file must be). Raised before anything is written where possible.

    Parameters
    ----------
    path : output concerned
    message : what is wrong
    flag : the command-line option that named it (``--out``), if any
    """

    def __init__(self, path: str | Path, message: str, flag: str | None = None) -> None:
        self.path = Path(path)
        self.flag = flag
        self.message = message
        super().__init__(f"{flag + ' ' if flag else ''}{self.path}: {message}")


class RinexError(InputFileError):
    """A RINEX file that cannot be read (unknown version, garbled or truncated record)."""


class NavigationCoverageError(PgnssError):
    """Navigation data that do not cover the observation span."""


class ConfigError(PgnssError):
    """A configuration that is invalid (unknown key, wrong type, impossible value)."""


class SolverError(PgnssError):
    """An estimator that cannot produce any solution (for example no epoch has a fix)."""


def one_line(exc: BaseException) -> str:
    """An exception's message as one line: GTSAM's run over a dozen (the first paragraph says
    what and where; the rest is advice and links)."""
    text = str(exc).strip()
    first = text.split("\n\n")[0]
    return " ".join(first.split())
