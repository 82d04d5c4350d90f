"""``seapath replay`` with heave, motion and the CSV in a second process (``seapath.service.pipeline``).

The worker must write the same bytes as the in-process path (the daemon keeps
that one), and its failures must reach the main process as an error, not as a
short file or a hang.
"""
from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from seapath import config as config_mod
from seapath.service.pipeline import PipelineError
from seapath.service.processor import MotionChain
from seapath.service.replay import PIPELINE_MIN_SAMPLES, ReplayInputs, run_replay, use_pipeline
from seapath.sim import dataset

LEVER = (-10.0, 2.0, -15.0)


@pytest.fixture(scope="module")
def transit(tmp_path_factory: pytest.TempPathFactory) -> ReplayInputs:
    """180 s of simulated transit: past the delayed-heave delay (150 s), so every motion column fills."""
    d = tmp_path_factory.mktemp("pipeline")
    info = dataset.write_dataset(d, "transit", 180.0, seed=3)
    return ReplayInputs(str(info.files["imu.txt"]), nmea=str(info.files["nmea.txt"]))


def both_ways(inputs: ReplayInputs, d: Path, cfg: config_mod.Config | None = None) -> tuple[bytes, bytes]:
    out = {}
    for staged in (False, True):
        path = d / f"solution-{staged}.csv"
        rep = run_replay(inputs, path, cfg, lever_arm_antenna=LEVER, progress=False, pipeline=staged)
        assert rep.pipelined is staged and rep.samples > 0
        out[staged] = path.read_bytes()
        assert (d / f"solution-{staged}-delayed.csv").exists()
    return out[False], out[True]


def test_second_process_writes_the_same_bytes(transit: ReplayInputs, tmp_path: Path) -> None:
    in_process, staged = both_ways(transit, tmp_path)
    lines = in_process.splitlines()
    assert len(lines) == 180 * 200 + 1                     # header + one row per IMU epoch
    last = dict(zip(lines[0].decode().split(","), lines[-1].decode().split(",")))
    assert last["heave"] and last["cg_lat"] and last["surge"]             # the motion columns are filled
    assert staged == in_process


def test_same_bytes_with_monitoring_points_and_delayed_heave(transit: ReplayInputs, tmp_path: Path) -> None:
    """Manual heave period, a short delay: the delayed heave fills in 180 s."""
    base = config_mod.Config()
    cfg = replace(base, heave=replace(base.heave, auto=False, period_s=8.0, delayed_heave_delay_s=60.0),
                  monitoring_point=(config_mod.MonitoringPointSection("crane", (20.0, -5.0, -10.0)),
                                    config_mod.MonitoringPointSection("sonar", (-3.0, 1.0, 6.0))))
    in_process, staged = both_ways(transit, tmp_path, cfg)
    lines = in_process.splitlines()
    last = dict(zip(lines[0].decode().split(","), lines[-1].decode().split(",")))
    assert last["delayed_heave"] and last["crane_delayed_heave"] and last["sonar_lat"]
    assert staged == in_process


def test_the_choice_of_path() -> None:
    assert use_pipeline(None, PIPELINE_MIN_SAMPLES - 1, None) is False     # small input: in process
    assert use_pipeline(None, PIPELINE_MIN_SAMPLES, lambda b: None) is False   # on_block wants complete blocks
    assert use_pipeline(False, 10**7, None) is False
    assert use_pipeline(True, 10, None) is True
    with pytest.raises(ValueError, match="on_block"):
        use_pipeline(True, 10, lambda b: None)


def test_a_worker_exception_is_raised_in_the_main_process(transit: ReplayInputs, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(self: MotionChain, block: object, segments: object) -> None:
        raise ValueError("heave filter on fire")

    monkeypatch.setattr(MotionChain, "complete", broken)       # the worker is forked: it inherits the patch
    with pytest.raises(PipelineError, match="heave filter on fire"):
        run_replay(transit, tmp_path / "s.csv", lever_arm_antenna=LEVER, progress=False, pipeline=True)


@pytest.mark.skipif("fork" not in __import__("multiprocessing").get_all_start_methods(), reason="needs fork")
def test_a_worker_that_dies_is_an_error(transit: ReplayInputs, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(MotionChain, "complete", lambda self, block, segments: os._exit(3))
    with pytest.raises(PipelineError, match="exit status 3"):
        run_replay(transit, tmp_path / "s.csv", lever_arm_antenna=LEVER, progress=False, pipeline=True)


def test_the_worker_s_error_is_the_replay_s_error(tmp_path: Path) -> None:
    """A long enough input uses the worker; when it cannot write, run_replay raises its error."""
    info = dataset.write_dataset(tmp_path, "transit", PIPELINE_MIN_SAMPLES / 200.0 + 5.0, seed=2)
    (tmp_path / "taken").mkdir()
    with pytest.raises(PipelineError, match="IsADirectoryError"):
        run_replay(ReplayInputs(str(info.files["imu.txt"]), nmea=str(info.files["nmea.txt"])), tmp_path / "taken",
                   progress=False, pipeline=True)


@pytest.mark.parametrize("flags", [[], ["--one-process"]])
def test_the_command_refuses_a_solution_path_it_cannot_write_before_any_work(tmp_path: Path, flags) -> None:
    info = dataset.write_dataset(tmp_path, "transit", 10.0, seed=2)
    (tmp_path / "taken").mkdir()
    r = subprocess.run([sys.executable, "-m", "seapath", "replay", "--imu", str(info.files["imu.txt"]),
                        "--nmea", str(info.files["nmea.txt"]), "--no-progress", *flags, "--solution",
                        str(tmp_path / "taken")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and f"--solution {tmp_path / 'taken'}: is a directory" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and "replayed" not in r.stderr
