"""The command line end to end, in subprocesses, as a user runs it."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pynmea2
import pytest

from seapath.io.nmea_in import NmeaDecoder
from seapath.outputs.solution import COLUMNS, read_solution

ROOT = Path(__file__).resolve().parent.parent


def seapath(*args, timeout=300, cwd=None):
    return subprocess.run([sys.executable, "-m", "seapath", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


@pytest.fixture(scope="module")
def transit(tmp_path_factory):
    out = tmp_path_factory.mktemp("transit")
    r = seapath("simulate", "--scenario", "transit", "--duration", 180, "--out", out)
    assert r.returncode == 0, r.stderr
    return out


def test_simulate_writes_the_replay_formats(transit):
    for name in ("imu.txt", "gnss.txt", "gnss_vel.txt", "nmea.txt", "truth.csv", "scenario.json"):
        assert (transit / name).stat().st_size > 0, name
    first = (transit / "imu.txt").read_text().splitlines()[:2]
    assert first[0].startswith("#") and len(first[1].split()) == 11


def test_simulate_replay_round_trip(transit, tmp_path):
    meta = json.loads((transit / "scenario.json").read_text())
    lever = ",".join(str(x) for x in meta["scenario"]["lever_imu_to_antenna_b"])
    sol = tmp_path / "solution.csv"
    r = seapath("replay", "--imu", transit / "imu.txt", "--nmea", transit / "nmea.txt",
                "--lever-arm-antenna", lever, "--solution", sol, "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "aiding used: gnss, heading, magnetometer, speedlog" in r.stderr
    s = read_solution(sol)
    assert tuple(s) == COLUMNS
    truth = np.genfromtxt(transit / "truth.csv", delimiter=",", names=True)
    assert len(s["t"]) == len(truth["t"]) and np.allclose(s["t"], truth["t"])
    late = s["t"] > 120
    assert np.sqrt(np.mean((s["roll"][late] - truth["roll"][late]) ** 2)) < 0.3
    assert np.sqrt(np.mean((s["pitch"][late] - truth["pitch"][late]) ** 2)) < 0.3
    dn = (s["lat"][late] - truth["lat"][late]) * 111e3
    assert np.sqrt(np.mean(dn**2)) < 5.0          # GNSS pass-through at the IMU, 0.5 m-class noise
    assert set(s["status"][late]) <= {"ALIGNING", "NOMINAL"}


def test_replay_reports_unsupported_or_missing_aiding(transit, tmp_path):
    r = seapath("replay", "--imu", transit / "imu.txt", "--aiding", "none", "--solution", tmp_path / "s.csv",
                "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "aiding used: none" in r.stderr
    r = seapath("replay", "--imu", transit / "imu.txt", "--aiding", "gnss", "--solution", tmp_path / "s.csv",
                "--no-progress")
    assert "aiding 'gnss' requested but the inputs provide no such data" in r.stderr


def test_bad_file_names_file_and_line(tmp_path):
    bad = tmp_path / "imu.txt"
    bad.write_text("# t ...\n0.01 0 0 0 0 0 -0.098\n0.02 0 0 0 0 0\n")
    r = seapath("replay", "--imu", bad, "--solution", tmp_path / "s.csv")
    assert r.returncode == 2
    assert f"{bad}:3:" in r.stderr and "expected 7 or 11" in r.stderr


@pytest.mark.parametrize("text, why", [("", "an empty file"), ("# t dtheta dv\n# nothing\n", "only comments")])
def test_an_imu_file_without_data_exits_2(tmp_path, text, why):
    """It used to exit 0 with an empty solution."""
    bad = tmp_path / "imu.txt"
    bad.write_text(text)
    r = seapath("replay", "--imu", bad, "--solution", tmp_path / "s.csv", "--no-progress")
    assert r.returncode == 2 and f"no data lines ({why})" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("args, words", [
    (["replay", "--imu", "x", "--solution", "y", "--aiding", "gps"], "expected 'none' or a comma-separated"),
    (["replay", "--imu", "x", "--solution", "y", "--lever-arm-antenna", "1,2"], "expected three finite"),
    (["simulate", "--scenario", "nosuch", "--duration", "1", "--out", "z"], "unknown scenario"),
    (["run", "--duration", "-3"], "expected a positive number"),
])
def test_bad_flags_exit_2(args, words):
    r = seapath(*args)
    assert r.returncode == 2 and words in r.stderr


def test_check_config_names_section_and_key(tmp_path):
    good = seapath("check-config", ROOT / "config" / "seapath.toml")
    assert good.returncode == 0, good.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[mru]\nlevel_time_s = -4\n")
    r = seapath("check-config", bad)
    assert r.returncode == 2 and "[mru] level_time_s" in r.stderr
    bad.write_text("[aiding]\nspeed_log = true\n")
    r = seapath("check-config", bad)
    assert r.returncode == 2 and "[aiding] speed_log: unknown key" in r.stderr


@pytest.mark.parametrize("toml, words", [
    ('[vessel]\nname = "MV/Aurora"\n', "[vessel] name: expected a zenoh key chunk"),
    ('[zenoh]\nkey_prefix = "a/**"\n', "[zenoh] key_prefix: expected a key expression without wildcards"),
    ("[zenoh]\nconfig_json5 = '{mode: '\n", "[zenoh] config_json5: zenoh cannot read it"),
])
def test_check_config_refuses_what_run_refuses(tmp_path, toml, words):
    """check-config said OK to these, which run then refused (one validation for both)."""
    bad = tmp_path / "bad.toml"
    bad.write_text(toml + f'[log]\ndirectory = "{tmp_path}"\n')
    for args in (("check-config", bad), ("run", "--config", bad, "--duration", "1")):
        r = seapath(*args)
        assert r.returncode == 2 and words in r.stderr, (args, r.returncode, r.stderr[-500:])
        assert "Traceback" not in r.stderr
    bad.write_text(toml + '[zenoh]\nenabled = false\n' if "[zenoh]" not in toml
                   else toml.replace("[zenoh]\n", "[zenoh]\nenabled = false\n"))
    assert seapath("check-config", bad).returncode == 0          # not used: not checked


def test_a_calibration_file_that_is_a_directory_is_a_config_error(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[imu]\ncalibration_file = "{tmp_path}"\n')
    r = seapath("check-config", cfg)
    assert r.returncode == 2 and "cannot read the calibration file (Is a directory)" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_run_writes_valid_telegrams_at_20_hz(tmp_path):
    cfg = tmp_path / "fast.toml"
    cfg.write_text(f'[source]\nrealtime = false\n[log]\ndirectory = "{tmp_path / "logs"}"\n')
    r = seapath("run", "--config", cfg, "--duration", 30, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    dec = NmeaDecoder()
    kinds: dict[str, int] = {}
    for line in lines:
        pynmea2.parse(line, check=True)
        kinds[line[1:6] if not line.startswith("$PSXN") else line[:8]] = kinds.get(line[1:6], 0) + 1
        dec.decode(line, 0.0)
    for name in ("INGGA", "INRMC", "INVTG", "INHDT", "INZDA"):
        assert kinds.get(name, 0) >= 20 * 29, (name, kinds)
    assert sum(1 for x in lines if x.startswith("$PSXN,23")) >= 20 * 29
    assert dec.counts["bad_checksum"] == 0 and dec.counts["garbled"] == 0
    # after levelling the attitude is valid and flagged so
    psxn20 = [x for x in lines if x.startswith("$PSXN,20")]
    assert psxn20[-1].split(",")[5].split("*")[0] in ("0", "1")
    last23 = [x for x in lines if x.startswith("$PSXN,23")][-1].split("*")[0].split(",")
    assert all(f != "" for f in last23[2:6])
    assert "roll" in r.stderr and "NOMINAL" in r.stderr or "ALIGNING" in r.stderr
    assert list((tmp_path / "logs").glob("solution-*Z.csv"))


def test_run_stops_cleanly_on_sigint(tmp_path):
    import signal
    import time
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[log]\ndirectory = "{tmp_path / "logs"}"\n')
    p = subprocess.Popen([sys.executable, "-m", "seapath", "run", "--config", str(cfg)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=5)
    assert p.returncode == 0, err
    assert out.count("$PSXN,23") >= 20              # ~2 s at 20 Hz after start-up
    assert "stopped at" in err
