"""seapath.logsetup: stderr plus a rotating file, reopen after logrotate, never fatal on an unwritable directory."""
from __future__ import annotations

import io
import logging
import os
from pathlib import Path

import pytest

from seapath import config, logsetup


@pytest.fixture
def clean_root():
    """Leave the root logger as the test found it (pytest's own handlers stay)."""
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield root
    for h in list(root.handlers):
        if h not in handlers:
            root.removeHandler(h)
            h.close()
    root.setLevel(level)


def ours(root: logging.Logger) -> list[logging.Handler]:
    return [h for h in root.handlers if getattr(h, logsetup._TAG, False)]


def test_writes_stderr_and_file_in_the_cli_format(tmp_path: Path, clean_root) -> None:
    err = io.StringIO()
    files = logsetup.install(tmp_path / "logs", "INFO", err)
    logging.getLogger("seapath.test").info("hello %d", 42)
    logging.getLogger("seapath.test").debug("not at INFO")
    files.close()
    text = (tmp_path / "logs" / "seapath.log").read_text()
    assert files.path is None and text == err.getvalue()
    assert text.count("\n") == 1 and text.rstrip().endswith("INFO seapath.test: hello 42")
    assert logsetup.FORMAT == "%(asctime)s %(levelname)s %(name)s: %(message)s"


def test_rotation_happens_at_the_size(tmp_path: Path, clean_root) -> None:
    files = logsetup.install(tmp_path, "INFO", io.StringIO(), max_bytes=2000, backups=3)
    line = "x" * 90                                # ~130 bytes per record with the time stamp and name
    for i in range(100):
        logging.getLogger("rot").info("%03d %s", i, line)
    files.close()
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["seapath.log", "seapath.log.1", "seapath.log.2", "seapath.log.3"]
    for name in names:
        assert os.path.getsize(tmp_path / name) <= 2000
    assert (tmp_path / "seapath.log.1").stat().st_size > 2000 - 200      # each rotated file was full
    last = (tmp_path / "seapath.log").read_text().splitlines()[-1]
    assert " 099 " in last                                               # the newest lines in the live file
    assert " 099 " not in (tmp_path / "seapath.log.1").read_text()


def test_zero_max_bytes_never_rotates(tmp_path: Path, clean_root) -> None:
    files = logsetup.install(tmp_path, "INFO", io.StringIO(), max_bytes=0)
    for i in range(200):
        logging.getLogger("rot").info("%03d %s", i, "y" * 100)
    files.close()
    assert [p.name for p in tmp_path.iterdir()] == ["seapath.log"]


def test_reopen_after_the_file_was_moved_writes_a_new_file_at_the_path(tmp_path: Path, clean_root) -> None:
    files = logsetup.install(tmp_path, "INFO", io.StringIO())
    lg = logging.getLogger("rotate")
    lg.info("before the move")
    path = tmp_path / "seapath.log"
    moved = tmp_path / "seapath.log-20240101"
    path.rename(moved)                             # what logrotate does (no copytruncate)
    lg.info("after the move, before SIGHUP")       # still goes to the open (moved) file
    assert not path.exists()
    files.reopen()
    lg.info("after reopen")
    files.close()
    assert path.exists()
    assert path.read_text().count("\n") == 1 and "after reopen" in path.read_text()
    old = moved.read_text()
    assert "before the move" in old and "before SIGHUP" in old and "after reopen" not in old


def test_reopen_when_the_directory_vanished_falls_back_to_stderr(tmp_path: Path, clean_root) -> None:
    err = io.StringIO()
    d = tmp_path / "logs"
    files = logsetup.install(d, "INFO", err)
    (d / "seapath.log").unlink()
    d.rmdir()
    files.reopen()                                 # must not raise
    logging.getLogger("x").info("still logging")
    assert files.file_handlers == [] and files.path is None
    assert "cannot reopen the log file" in err.getvalue() and "still logging" in err.getvalue()
    files.close()


def test_unwritable_directory_gives_stderr_only_with_a_warning(tmp_path: Path, clean_root) -> None:
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("a file where the log directory should be\n")   # fails for root as well
    err = io.StringIO()
    files = logsetup.install(blocker / "logs", "INFO", err)
    logging.getLogger("seapath.x").info("navigating anyway")
    files.close()
    out = err.getvalue()
    assert files.file_handlers == []
    assert "WARNING seapath.logsetup: cannot write log files in" in out and "logging to stderr only" in out
    assert "navigating anyway" in out


def test_install_twice_does_not_duplicate_handlers(tmp_path: Path, clean_root) -> None:
    err = io.StringIO()
    basic = logging.StreamHandler(err)             # what logging.basicConfig in seapath/cli.py adds first
    clean_root.addHandler(basic)
    first = logsetup.install(tmp_path, "INFO", err)
    second = logsetup.install(tmp_path, "DEBUG", err)
    assert len(ours(clean_root)) == 2
    assert basic not in clean_root.handlers
    logging.getLogger("dup").info("once")
    assert err.getvalue().count("once") == 1
    assert (tmp_path / "seapath.log").read_text().count("once") == 1
    assert clean_root.level == logging.DEBUG and first.file_handlers[0].stream is None   # the first is closed
    second.close()
    assert ours(clean_root) == []


def test_install_from_the_log_section(tmp_path: Path, clean_root) -> None:
    cfg = config.from_dict({"log": {"directory": str(tmp_path / "d"), "level": "WARNING",
                                    "file_max_bytes": 4096, "file_backups": 2}})
    files = logsetup.install_from_config(cfg.log, io.StringIO())
    fh = files.file_handlers[0]
    assert (fh.maxBytes, fh.backupCount) == (4096, 2) and clean_root.level == logging.WARNING
    files.close()
    with pytest.raises(ValueError, match="expected a logging level"):
        logsetup.install(tmp_path, "LOUD", io.StringIO())


@pytest.mark.parametrize("key, value", [("file_max_bytes", -1), ("file_max_bytes", 2**41), ("file_backups", 0),
                                        ("file_backups", 1.5)])
def test_log_keys_are_range_checked(key: str, value: object) -> None:
    with pytest.raises(config.ConfigError, match=rf"\[log\] {key}"):
        config.from_dict({"log": {key: value}})
