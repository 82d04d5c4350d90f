"""Shared helpers of the benchmarks: run the processor over a simulated scenario and score it."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from seapath import config as config_mod
from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
from seapath.service.processor import ImuArrays, Processor, SolutionBlock
from seapath.sim.imu import TruthBlock
from seapath.sim.scenarios import Scenario, get_scenario
from seapath.sim.simulator import LiveSimulator


@dataclass
class Run:
    solution: SolutionBlock
    truth: TruthBlock
    wall_s: float            # processor time only (simulation excluded)
    processor: Processor
    sensor_truth: Any = None           # the simulator's drawn constant IMU errors (SensorTruth)
    accel_bias: np.ndarray | None = None   # (N, 3) the true accelerometer bias at the solution epochs [m/s^2]

    def errors_deg(self) -> dict[str, np.ndarray]:
        s, tr = self.solution, self.truth
        wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi
        return {"roll": np.degrees(s.roll - tr.euler[:, 0]), "pitch": np.degrees(s.pitch - tr.euler[:, 1]),
                "heading": np.degrees(wrap(s.heading - tr.euler[:, 2]))}


def installation_config(scn: Scenario, **aiding: Any) -> config_mod.Config:
    """The configuration an installer would enter for the simulated vessel."""
    cfg = config_mod.Config()
    vessel = replace(cfg.vessel, lever_arm_imu_to_cg_m=tuple(scn.lever_imu_to_cg_b),
                     lever_arm_imu_to_antenna_m=tuple(scn.lever_imu_to_antenna_b),
                     initial_latitude_deg=scn.start_lat_deg)
    heading_sigma = scn.heading.sigma_deg if scn.heading is not None else cfg.aiding.heading_sigma_deg
    aiding.setdefault("heading_sigma_deg", heading_sigma)          # the installed heading device's spec
    return replace(cfg, vessel=vessel, aiding=replace(cfg.aiding, geoid_separation_m=scn.geoid_sep_m, **aiding))


def run_scenario(scenario: Scenario | str, duration_s: float, aiding: set[str], seed: int = 1,
                 cfg: config_mod.Config | None = None, block_s: float = 1.0) -> Run:
    scn = get_scenario(scenario)
    sim = LiveSimulator(scn, seed=seed)
    cfg = cfg or installation_config(scn)
    proc = Processor(cfg, None, aiding)
    dec, asm = NmeaDecoder(), NmeaGnssAssembler()
    sols, truths, biases, wall = [], [], [], 0.0
    t_end = sim.t_s + duration_s
    while sim.t_s < t_end - 1e-9:
        b = sim.next_block(min(block_s, t_end - sim.t_s))
        t0 = time.perf_counter()
        events = []
        for t, line in b.nmea:
            events.extend(asm.feed(dec.decode(line, t)))
        sols.append(proc.push(ImuArrays(b.t, b.dtheta, b.dv, b.temperature, b.mag), events))
        wall += time.perf_counter() - t0
        truths.append(b.truth)
        biases.append(b.accel_bias)
    return Run(SolutionBlock.concat(sols), TruthBlock.concatenate(truths), wall, proc, sim.sensor_truth,
               np.concatenate(biases) if biases else np.zeros((0, 3)))


def roll_pitch_sigma(sigma_att: np.ndarray, heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1-sigma of roll and pitch [rad] from the solution's N, E tilt sigmas, at the true heading."""
    sN, sE = sigma_att[:, 0], sigma_att[:, 1]
    c, sn = np.cos(heading), np.sin(heading)
    return np.sqrt((c * sN) ** 2 + (sn * sE) ** 2), np.sqrt((sn * sN) ** 2 + (c * sE) ** 2)


def tilt_misleads(e_roll: np.ndarray, e_pitch: np.ndarray, s_roll: np.ndarray, s_pitch: np.ndarray) -> np.ndarray:
    """Where roll or pitch is off by more than max(0.1 deg, 3 sigma): hazardously misleading if the
    solution says NOMINAL there (issue: integrity). A NaN error (no value output) is not."""
    lim = math.radians(0.1)
    bad = (np.abs(e_roll) > np.maximum(lim, 3 * s_roll)) | (np.abs(e_pitch) > np.maximum(lim, 3 * s_pitch))
    return bad & np.isfinite(e_roll) & np.isfinite(e_pitch)


def rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def maxabs(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else math.nan
