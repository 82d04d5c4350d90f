"""config/examples/*.toml pass ``seapath check-config``; malformed values exit 2 naming section and key.

As a user runs it: ``seapath check-config FILE`` in a subprocess, including the
values that are wrong only with the other keys (telegram names, input roles and
transports, health limits: ``seapath.service.daemon.check_runtime``).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from seapath import config
from seapath.outputs.publisher import check_section

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "config" / "examples").glob("*.toml"))


def check_config(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "seapath", "check-config", str(path)], capture_output=True,
                          text=True, timeout=60)


def test_the_examples_are_there() -> None:
    names = {p.name for p in EXAMPLES}
    assert {"vessel.toml", "zenoh_router.toml"} <= names


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_passes_check_config(path: Path) -> None:
    r = check_config(path)
    assert r.returncode == 0, r.stderr
    assert f"{path}: OK" in r.stderr
    assert r.stdout.lstrip().startswith("{")                  # the effective configuration, as JSON


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_outputs_pass_the_run_time_checks(path: Path) -> None:
    """Telegram names, -450 groups, paths: what ``seapath run`` checks before it opens anything."""
    for section in config.load(path).output:
        check_section(section)


def test_vessel_example_is_the_installation_it_describes() -> None:
    cfg = config.load(ROOT / "config" / "examples" / "vessel.toml")
    inputs = {i.name: i for i in cfg.input}
    assert [(i.kind, i.role) for i in cfg.input] == [("serial", "imu"), ("serial", "gnss"),
                                                     ("serial", "heading"), ("serial", "speedlog")]
    assert inputs["imu"].baud == 115200 and inputs["gnss"].baud == 38400
    kinds = [o.kind for o in cfg.output]
    assert {"udp", "serial", "iec450"} <= set(kinds)
    assert any("TSS1" in o.telegrams for o in cfg.output if o.kind == "serial")
    assert all(not o.address.startswith("127.") for o in cfg.output if o.kind == "udp")  # a real destination
    assert cfg.vessel.lever_arm_imu_to_antenna_m != (0.0, 0.0, 0.0)


# (file text, words the error must contain): each a section and its key
BAD = {
    "negative baud": ('[[input]]\nkind = "serial"\nrole = "gnss"\npath = "/dev/ttyS1"\nbaud = -9600\n',
                      "[input #1] baud: expected a value in [50, 4000000], found -9600"),
    "string for an integer": ('[[input]]\nkind = "serial"\nrole = "gnss"\nbaud = "38400"\n',
                              "[input #1] baud: expected an integer, found '38400'"),
    "string for a number": ('[mru]\nlevel_time_s = "ten"\n', "[mru] level_time_s: expected a number"),
    "second of several inputs, by name": ('[[input]]\nkind = "udp"\nrole = "imu"\nport = 5001\n[[input]]\n'
                                          'name = "gyro"\nkind = "serial"\nrole = "heading"\nbaud = 0\n',
                                          '[input #2 "gyro"] baud: expected a value in'),
    "unknown key": ('[log]\nrotate = true\n', "[log] rotate: unknown key"),
    "unknown section": ('[logging]\nlevel = "INFO"\n', "[logging]: unknown section"),
    "infinity": ('[aiding]\nmagnetic_variation_deg = inf\n',
                 "[aiding] magnetic_variation_deg: expected a finite number"),
    "lever arm out of range": ('[vessel]\nlever_arm_imu_to_antenna_m = [0.0, 0.0, -250.0]\n',
                               "[vessel] lever_arm_imu_to_antenna_m: expected a value in [-200.0, 200.0]"),
    "lever arm of two numbers": ('[vessel]\nlever_arm_imu_to_cg_m = [1.0, 2.0]\n',
                                 "[vessel] lever_arm_imu_to_cg_m: expected a list of 3 numbers"),
    "unknown choice": ('[[output]]\nkind = "udp"\ninvalid_data = "zero"\n',
                       "[output #1] invalid_data: expected one of flag, omit"),
    "log size negative": ('[log]\nfile_max_bytes = -1\n', "[log] file_max_bytes: expected a value in"),
    "log backups as float": ('[log]\nfile_backups = 2.5\n', "[log] file_backups: expected an integer"),
}

# NaN where it does not mean "not set", and what needs the other keys (seapath.service.daemon.check_runtime)
RUNTIME = {
    "NaN in a key without a 'not set' meaning": ('[mru]\ngate_sigma = nan\n', "[mru] gate_sigma"),
    "NaN in a lever arm": ('[vessel]\nlever_arm_imu_to_cg_m = [0.0, nan, 0.0]\n', "[vessel] lever_arm_imu_to_cg_m"),
    "unknown telegram name": ('[[output]]\nkind = "udp"\ntelegrams = ["GGA", "HDX"]\n', "telegrams: unknown HDX"),
    "two IMU inputs": ('[[input]]\nkind = "udp"\nrole = "imu"\nport = 5001\n[[input]]\nkind = "udp"\nrole = "imu"\n'
                       'port = 5002\n', "[[input]] role"),
    "pps on a UDP input": ('[[input]]\nkind = "serial"\nrole = "imu"\npath = "/dev/ttyS1"\n[[input]]\nkind = "udp"\n'
                           'role = "gnss"\nport = 5002\npps_line = "dcd"\n', "pps_line needs kind serial"),
    "health degraded after invalid": ('[health]\ngnss_degraded_after_s = 20.0\ngnss_invalid_after_s = 10.0\n',
                                      "[health]"),
}


@pytest.mark.parametrize("text, words", BAD.values(), ids=BAD.keys())
def test_malformed_value_exits_2_naming_section_and_key(tmp_path: Path, text: str, words: str) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    r = check_config(bad)
    assert r.returncode == 2, r.stderr
    assert words in r.stderr and str(bad) in r.stderr
    assert r.stderr.startswith("seapath check-config: error:") and r.stderr.count("\n") == 1   # one line
    assert r.stdout == ""


@pytest.mark.parametrize("text, words", RUNTIME.values(), ids=RUNTIME.keys())
def test_value_wrong_only_in_context_exits_2(tmp_path: Path, text: str, words: str) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    r = check_config(bad)
    assert r.returncode == 2 and words in r.stderr


def test_nan_where_it_means_not_set_is_accepted(tmp_path: Path) -> None:
    ok = tmp_path / "ok.toml"
    ok.write_text("[vessel]\ninitial_latitude_deg = nan\n[aiding]\nmagnetic_variation_deg = nan\n")
    assert check_config(ok).returncode == 0


def test_run_rejects_an_unknown_telegram_before_it_starts(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(f'[[output]]\nkind = "udp"\ntelegrams = ["GGA", "HDX"]\n[log]\ndirectory = "{tmp_path / "logs"}"\n')
    r = subprocess.run([sys.executable, "-m", "seapath", "run", "--config", str(bad), "--duration", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "[[output]] telegrams: unknown HDX" in r.stderr


def test_a_renamed_key_still_loads_with_a_warning(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """Files and recordings written before ``[aiding] magnetic`` became ``magnetometer`` still load."""
    old = tmp_path / "old.toml"
    old.write_text("[aiding]\nmagnetic = false\n")
    with caplog.at_level("WARNING", logger="seapath.config"):
        cfg = config.load(old)
    assert cfg.aiding.magnetometer is False
    assert "[aiding] magnetic: renamed magnetometer" in caplog.text
    both = tmp_path / "both.toml"
    both.write_text("[aiding]\nmagnetic = false\nmagnetometer = true\n")
    r = check_config(both)
    assert r.returncode == 2 and "[aiding] magnetic: unknown key" in r.stderr
