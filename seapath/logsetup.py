"""Logging of the daemon: the standard library, to stderr and to rotating files.

Problem: on a vessel the daemon runs for months under systemd. Its log must
reach the journal (stderr) and files under ``[log] directory`` that survive
the journal's own rotation, bounded in size, and an external ``logrotate``
must be able to move the file away and tell the daemon (SIGHUP) to write a
new one at the same path. A log directory that cannot be written is no reason
to stop navigating.

Assumptions: the root logger is ours (the daemon's process); other handlers
on it (pytest's capture, for instance) are left alone, except a plain stderr
``StreamHandler`` on the same stream that :func:`logging.basicConfig` made, which
would print every line twice. The file is ``<directory>/seapath.log``, rotated
by :class:`logging.handlers.RotatingFileHandler` at ``[log] file_max_bytes``
(0: never, leave it to logrotate) into ``seapath.log.1`` ... ``.<file_backups>``.

Use::

    files = logsetup.install(cfg.log.directory, cfg.log.level,
                             max_bytes=cfg.log.file_max_bytes, backups=cfg.log.file_backups)
    ...                       # on SIGHUP (the handler only sets an event): files.reopen()
    files.close()
"""
from __future__ import annotations

import logging
import logging.handlers
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from seapath.config import LogSection

FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"     # as seapath/cli.py
FILE_NAME = "seapath.log"
DEFAULT_MAX_BYTES = 10 * 2**20
DEFAULT_BACKUPS = 5
_TAG = "_seapath_logsetup"          # attribute marking the handlers install() added

log = logging.getLogger(__name__)


@dataclass
class LogFiles:
    """The handlers :func:`install` added to the root logger."""

    stream_handler: logging.Handler
    file_handlers: list[logging.handlers.RotatingFileHandler] = field(default_factory=list)
    path: Path | None = None        # the log file, None when logging to stderr only

    def reopen(self) -> None:
        """Close and reopen each log file at its path (after logrotate moved it: a new file)."""
        for h in list(self.file_handlers):
            h.acquire()
            try:
                if h.stream is not None:
                    h.stream.close()
                    h.stream = None          # type: ignore[assignment]
                h.stream = h._open()
            except OSError as e:
                self._drop(h, f"cannot reopen the log file {h.baseFilename}: {e}; logging to stderr only")
            finally:
                h.release()

    def close(self) -> None:
        """Remove and close every handler of this installation."""
        root = logging.getLogger()
        for h in [self.stream_handler, *self.file_handlers]:
            root.removeHandler(h)
            try:
                h.close()
            except OSError:             # a full disk: the last lines are lost, the stop goes on
                pass
        self.file_handlers = []
        self.path = None

    def _drop(self, h: logging.Handler, message: str) -> None:
        logging.getLogger().removeHandler(h)
        self.file_handlers.remove(h)
        self.path = None
        log.warning("%s", message)


def _level(name: str) -> int:
    levels = logging.getLevelNamesMapping()
    if name.upper() not in levels:
        raise ValueError(f"expected a logging level ({', '.join(levels)}), found {name!r}")
    return levels[name.upper()]


def _remove_previous(root: logging.Logger, stream: TextIO) -> None:
    """Handlers of an earlier install(), and basicConfig's handler on the same stream."""
    for h in list(root.handlers):
        same_stream = type(h) is logging.StreamHandler and getattr(h, "stream", None) is stream
        if getattr(h, _TAG, False) or same_stream:
            root.removeHandler(h)
            if getattr(h, _TAG, False):
                h.close()


def _file_handler(directory: Path, max_bytes: int, backups: int) -> logging.handlers.RotatingFileHandler:
    directory.mkdir(parents=True, exist_ok=True)
    return logging.handlers.RotatingFileHandler(directory / FILE_NAME, maxBytes=max_bytes, backupCount=backups,
                                                encoding="utf-8")


def install(directory: str | Path, level: str, stream: TextIO | None = None, *,
            max_bytes: int = DEFAULT_MAX_BYTES, backups: int = DEFAULT_BACKUPS) -> LogFiles:
    """Configure the root logger: ``stream`` (default stderr) and ``<directory>/seapath.log``.

    Idempotent: a second call replaces the handlers of the first. A directory
    that cannot be created or written gives one warning on ``stream`` and
    logging to ``stream`` only; it never raises for that.
    """
    stream = sys.stderr if stream is None else stream
    level_no = _level(level)
    root = logging.getLogger()
    _remove_previous(root, stream)
    fmt = logging.Formatter(FORMAT)
    console = logging.StreamHandler(stream)
    files = LogFiles(console)
    handlers: list[logging.Handler] = [console]
    try:
        fh = _file_handler(Path(directory), max_bytes, backups)
        files.file_handlers.append(fh)
        files.path = Path(fh.baseFilename)
        handlers.append(fh)
        problem = None
    except OSError as e:
        problem = f"cannot write log files in {directory}: {e}; logging to stderr only"
    for h in handlers:
        h.setFormatter(fmt)
        setattr(h, _TAG, True)
        root.addHandler(h)
    root.setLevel(level_no)
    if problem:
        log.warning("%s", problem)
    return files


def install_from_config(section: LogSection, stream: TextIO | None = None, level: str | None = None) -> LogFiles:
    """:func:`install` with the ``[log]`` section (``level`` overrides it, e.g. for ``-v``)."""
    return install(section.directory, level or section.level, stream,
                   max_bytes=section.file_max_bytes, backups=section.file_backups)
