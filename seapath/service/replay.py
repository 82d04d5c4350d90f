"""Replay: the daemon's processing, as fast as possible, over recorded files.

Inputs are the replay formats of :mod:`seapath.io.textfiles`. GNSS position and
velocity files and a time-tagged NMEA log may be combined; all aiding records
are merged by time and met with the IMU samples by
:class:`~seapath.service.processor.Processor`, the same object ``seapath run`` uses.
On two cores a long replay runs the heave, motion and CSV chain, which feeds
nothing back, in a second process (:mod:`seapath.service.pipeline`): the same bytes.
"""
from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from seapath import config as config_mod
from seapath.calibration import calfile
from seapath.fusion.types import CourseOverGround, GnssFix, GnssVelocity, Heading, SpeedLog
from seapath.io import textfiles
from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
from seapath.outputs.solution import SolutionWriter
from seapath.outputs.solution import delayed_path, write_delayed
from seapath.service import health
from seapath.service.pipeline import SolutionStage
from seapath.service.processor import AIDING, ImuArrays, Processor
from seapath.service.progress import Progress

log = logging.getLogger(__name__)
CHUNK_SAMPLES = 1000
PIPELINE_MIN_SAMPLES = 20_000    # below this (100 s at 200 Hz) a second process does not pay for itself


@dataclass
class ReplayInputs:
    imu: str
    nmea: str | None = None
    gnss: str | None = None
    gnss_vel: str | None = None


@dataclass
class ReplayReport:
    samples: int = 0
    duration_s: float = 0.0
    wall_s: float = 0.0                  # from the start of reading the inputs to the last file written
    aiding_used: tuple[str, ...] = ()
    aiding_notes: list[str] = field(default_factory=list)
    nmea_counts: dict[str, int] = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=dict)
    alignment_time_s: float | None = None
    warnings: list[str] = field(default_factory=list)
    delayed: list[Any] = field(default_factory=list)          # lagged smoother estimates (delayed output)
    smoother: dict[str, float] = field(default_factory=dict)
    pipelined: bool = False              # heave, motion and the CSV ran in a second process (seapath.service.pipeline)
    lever_arm_m: tuple[float, ...] | None = None     # the smoother's estimate of the antenna lever arm, at the end
    lever_arm_sigma_m: float = math.nan
    lever_arm_configured_m: tuple[float, ...] = ()
    integrity: tuple[str, str] = ("", "")           # the integrity monitor's state and reason at the end

    @property
    def realtime_factor(self) -> float:
        return self.duration_s / self.wall_s if self.wall_s > 0 else math.inf


def load_events(inputs: ReplayInputs) -> tuple[list[Any], dict[str, int], list[str]]:
    """All aiding records of the inputs, sorted by time, with the NMEA decoder's counts."""
    events: list[Any] = []
    warnings: list[str] = []
    counts: dict[str, int] = {}
    if inputs.gnss:
        pos = textfiles.read_gnss_positions(inputs.gnss)
        events.extend(pos.fixes())
        warnings.extend(pos.warnings)
    if inputs.gnss_vel:
        vel = textfiles.read_gnss_velocities(inputs.gnss_vel)
        events.extend(vel.velocities())
        warnings.extend(vel.warnings)
    if inputs.nmea:
        decoder = NmeaDecoder()
        assembler = NmeaGnssAssembler()
        for result in textfiles.decode_nmea_log(inputs.nmea, decoder):
            events.extend(assembler.feed(result))
        counts = dict(decoder.counts)
    events.sort(key=lambda e: e.t)
    return events, counts, warnings


def provided_aiding(events: Iterable[Any], imu_has_mag: bool) -> set[str]:
    kinds = {GnssFix: "gnss", GnssVelocity: "gnss", CourseOverGround: "gnss", Heading: "heading",
             SpeedLog: "speedlog"}
    found = {kinds[type(e)] for e in events if type(e) in kinds}
    if imu_has_mag:
        found.add("magnetometer")
    return found


def aiding_notes(used: set[str], requested: set[str] | None, provided: set[str]) -> list[str]:
    """Plain words on what each aiding source does in this version (never silently ignored)."""
    notes = []
    if requested is not None:
        for a in sorted(requested - provided):
            notes.append(f"aiding '{a}' requested but the inputs provide no such data")
    if "gnss" in used:
        notes.append("gnss: factor-graph smoother (position, velocity, heading) feeds attitude and biases "
                     "back to the MRU core; lagged estimates are written as the delayed solution")
    if "magnetometer" in used:
        notes.append("magnetometer: heading from the magnetometer (eq. 10) only with "
                     "[aiding] magnetic_variation_deg set")
    return notes


def use_pipeline(requested: bool | None, samples: int, on_block: Callable[[Any], None] | None) -> bool:
    """Whether the heave/motion/CSV chain runs in a second process (:mod:`seapath.service.pipeline`).

    ``requested`` True or False decides; None: when there are two cores to use, the
    input is long enough to pay for the worker, and no ``on_block`` callback wants
    complete blocks in this process.
    """
    if requested is not None:
        if requested and on_block is not None:
            raise ValueError("run_replay: on_block needs complete blocks in this process; expected pipeline=False")
        return requested
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return on_block is None and cores >= 2 and samples >= PIPELINE_MIN_SAMPLES


def _feed(proc: Processor, imu: Any, events: list[Any], out: SolutionWriter | SolutionStage, states: Any,
          progress: bool, on_block: Callable[[Any], None] | None) -> None:
    """Push the IMU in chunks of ``CHUNK_SAMPLES`` with the records up to each chunk's end; write each block."""
    bar = Progress(float(len(imu)), "replay") if progress else None
    ev_i = 0
    for i0 in range(0, len(imu), CHUNK_SAMPLES):
        i1 = min(i0 + CHUNK_SAMPLES, len(imu))
        t_end = imu.t[i1 - 1]
        j = ev_i
        while j < len(events) and events[j].t <= t_end:
            j += 1
        block = proc.push(ImuArrays(imu.t[i0:i1], imu.dtheta[i0:i1], imu.dv[i0:i1],
                                    imu.temperature[i0:i1], imu.mag[i0:i1]), events[ev_i:j])
        health.feed_records(states, block.t, events[ev_i:j])
        snap = proc.snapshot
        block.health = [states.evaluate(snap.status, snap.integrity, snap.integrity_reason)] * block.t.size
        ev_i = j
        if isinstance(out, SolutionStage):
            out.write(block, proc.take_motion_inputs())
        else:
            out.write(block)
        if on_block is not None:
            on_block(block)
        if bar:
            bar.update(i1)
    if bar:
        bar.close()


def run_replay(inputs: ReplayInputs, solution_path: str | Path, cfg: config_mod.Config | None = None,
               aiding: set[str] | None = None, lever_arm_antenna: tuple[float, float, float] | None = None,
               progress: bool = True, on_block: Callable[[Any], None] | None = None,
               pipeline: bool | None = None) -> ReplayReport:
    """Process the inputs and write the solution CSV; returns a report of what happened.

    ``pipeline`` (see :func:`use_pipeline`): heave, motion and the CSV in a second
    process, the same bytes as in this one.
    """
    start = time.perf_counter()                  # wall_s: files read, processed and written
    cfg = cfg or config_mod.Config()
    if lever_arm_antenna is not None:
        cfg = replace(cfg, vessel=replace(cfg.vessel, lever_arm_imu_to_antenna_m=tuple(lever_arm_antenna)))
    imu = textfiles.read_imu(inputs.imu, max_gap_s=cfg.imu.max_gap_s)
    events, counts, warnings = load_events(inputs)
    provided = provided_aiding(events, bool(np.isfinite(imu.mag).any()))
    used = provided & (set(AIDING) if aiding is None else aiding)
    cal_path = config_mod.calibration_path(cfg)
    calibration = calfile.load_calibration(cal_path) if cal_path else None
    staged = use_pipeline(pipeline, len(imu), on_block)
    with (SolutionStage(cfg, solution_path) if staged else SolutionWriter(solution_path)) as out:
        proc = Processor(cfg, calibration, used, export_motion=staged)
        report = ReplayReport(samples=len(imu), aiding_used=tuple(sorted(used)),
                              aiding_notes=aiding_notes(used, aiding, provided), nmea_counts=counts,
                              warnings=list(imu.warnings) + warnings, pipelined=staged)
        for note in report.aiding_notes:
            log.info(note)
        _feed(proc, imu, events, out, health.sensor_time_health(
            sorted(used & {"gnss", "heading", "speedlog"}), lambda: proc.snapshot.t, health.rules(cfg.health)),
            progress, on_block)
        out.close()
    proc.flush_events()
    report.delayed = proc.gnss.take_delayed() if proc.gnss is not None else []
    report.smoother = proc.gnss.stats() if proc.gnss is not None else {}
    proc.close()
    if report.delayed:
        write_delayed(delayed_path(solution_path), report.delayed)
    report.wall_s = time.perf_counter() - start
    report.duration_s = float(imu.t[-1] - imu.t[0]) if len(imu) > 1 else 0.0
    report.counters = proc.snapshot.counters
    report.alignment_time_s = proc.mru.alignment_time_s
    snap = proc.snapshot
    report.integrity = (snap.integrity, snap.integrity_reason)
    report.lever_arm_configured_m = tuple(cfg.vessel.lever_arm_imu_to_antenna_m)
    if all(math.isfinite(x) for x in snap.lever_arm_m):
        report.lever_arm_m, report.lever_arm_sigma_m = snap.lever_arm_m, snap.lever_arm_sigma_m
    return report
