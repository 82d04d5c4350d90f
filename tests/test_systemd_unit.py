"""config/systemd: the unit file runs seapath unprivileged, restarts it, stops it with SIGTERM, reloads with SIGHUP."""
from __future__ import annotations

import configparser
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
UNIT = ROOT / "config" / "systemd" / "seapath.service"
LOGROTATE = ROOT / "config" / "systemd" / "seapath-logrotate"
INSTALL = ROOT / "docs" / "INSTALL.md"
EXEC = "/opt/seapath/venv/bin/seapath"


def unit() -> configparser.ConfigParser:
    p = configparser.ConfigParser(strict=False, interpolation=None, delimiters=("=",))
    p.optionxform = str                                   # systemd keys are case-sensitive
    p.read_string(UNIT.read_text(encoding="utf-8"))
    return p


def test_service_runs_seapath_as_an_unprivileged_user() -> None:
    s = unit()["Service"]
    assert s["User"] == "seapath" and s["Group"] == "seapath"
    assert "dialout" in s["SupplementaryGroups"].split()
    assert s["ExecStart"] == f"{EXEC} run --config /etc/seapath/seapath.toml"
    assert s["WorkingDirectory"] == "/var/lib/seapath"
    assert s["NoNewPrivileges"] == "yes" and s["ProtectSystem"] == "strict"
    assert s["ReadWritePaths"].split() == ["/var/lib/seapath"]
    assert s["ProtectHome"] == "yes" and s["PrivateTmp"] == "yes"


def test_service_restarts_stops_and_reloads() -> None:
    p = unit()
    s = p["Service"]
    assert s["Restart"] in ("on-failure", "always") and float(s["RestartSec"]) <= 5
    assert s["KillSignal"] == "SIGTERM" and float(s["TimeoutStopSec"]) >= 2   # the daemon stops within 2 s
    assert s["ExecReload"] == "/bin/kill -HUP $MAINPID"
    assert p["Unit"]["StartLimitIntervalSec"] == "0"
    assert p["Install"]["WantedBy"] == "multi-user.target"


def test_logrotate_snippet_reloads_the_daemon() -> None:
    text = LOGROTATE.read_text(encoding="utf-8")
    assert "/var/lib/seapath/logs/seapath.log {" in text
    assert "postrotate" in text and "systemctl reload seapath" in text and "endscript" in text
    assert "copytruncate" not in text.replace("no copytruncate", "")      # SIGHUP reopens: no truncation
    assert text.count("{") == text.count("}") == 1


def test_install_doc_names_the_paths_of_the_unit() -> None:
    doc = INSTALL.read_text(encoding="utf-8")
    for words in ("useradd", "dialout", "/opt/seapath/venv", "/etc/seapath/seapath.toml", "/var/lib/seapath",
                  "systemctl enable", "journalctl -u seapath", "logrotate", "seapath replay --recording",
                  "seapath check-config", "solution-"):
        assert words in doc, words


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_systemd_analyze_verify(tmp_path: Path) -> None:
    """The unit as systemd reads it, with ExecStart pointed at this machine's seapath (it must exist)."""
    exe = shutil.which("seapath")
    if exe is None:
        pytest.skip("no seapath executable on PATH")
    copy = tmp_path / "seapath.service"
    copy.write_text(UNIT.read_text(encoding="utf-8").replace(EXEC, exe), encoding="utf-8")
    r = subprocess.run(["systemd-analyze", "verify", str(copy)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "Unknown" not in r.stderr and "ignoring" not in r.stderr, r.stderr


HELPER = """
import logging, signal, sys, threading
from seapath import logsetup
files = logsetup.install(sys.argv[1], "INFO")
hup = threading.Event()
signal.signal(signal.SIGHUP, lambda *_: hup.set())     # as the daemon: the handler only sets an event
log = logging.getLogger("helper")
log.info("before rotation")
print("ready", flush=True)
if hup.wait(30):
    files.reopen()
    log.info("after reopen")
    print("reopened", flush=True)
files.close()
"""


@pytest.mark.skipif(shutil.which("logrotate") is None, reason="logrotate is not installed")
def test_logrotate_moves_the_file_and_sighup_gives_a_new_one(tmp_path: Path) -> None:
    """The shipped snippet, run by logrotate on a temporary directory; postrotate signals a logsetup process."""
    import getpass
    import sys
    logs = tmp_path / "logs"
    proc = subprocess.Popen([sys.executable, "-c", HELPER, str(logs)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        user = getpass.getuser()
        conf = (LOGROTATE.read_text(encoding="utf-8")
                .replace("/var/lib/seapath/logs/seapath.log", str(logs / "seapath.log"))
                .replace("seapath seapath", f"{user} {user}")
                .replace("systemctl reload seapath", f"kill -HUP {proc.pid}"))
        (tmp_path / "logrotate.conf").write_text(conf)
        r = subprocess.run(["logrotate", "--force", "--state", str(tmp_path / "state"), str(tmp_path / "logrotate.conf")],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        assert proc.stdout.readline().strip() == "reopened"
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    rotated = [p for p in logs.iterdir() if p.name.startswith("seapath.log-")]
    assert len(rotated) == 1 and "before rotation" in rotated[0].read_text()      # delaycompress: not yet .gz
    current = (logs / "seapath.log").read_text()
    assert "after reopen" in current and "before rotation" not in current
