"""Sensor sources for ``seapath run``.

The foundation has one: the built-in vessel simulator, which gives IMU blocks
and time-tagged NMEA lines exactly as a real installation would (GNSS, heading
and speed log over NMEA). Real serial/UDP/TCP inputs come with the I/O issue.
"""
from __future__ import annotations

import logging
from dataclasses import replace

from .config import Config, SourceSection
from .processor import ImuArrays

log = logging.getLogger(__name__)


class SimulatorSource:
    """The built-in simulator, read in blocks of ``block_s`` seconds of sensor time."""

    def __init__(self, section: SourceSection, block_s: float = 0.05) -> None:
        from .sim.scenarios import SCENARIOS
        from .sim.simulator import LiveSimulator
        if section.scenario not in SCENARIOS:
            from .errors import ConfigError
            raise ConfigError(f"[source] scenario: expected one of {', '.join(SCENARIOS)}, "
                              f"found {section.scenario!r}")
        self.sim = LiveSimulator(section.scenario, seed=section.seed)
        self.scenario = self.sim.scenario
        self.block_s = block_s

    def adjust_config(self, cfg: Config) -> Config:
        """The simulated installation: lever arms, start latitude and geoid of the scenario."""
        s = self.scenario
        vessel = replace(cfg.vessel, lever_arm_imu_to_cg_m=tuple(-x for x in s.lever_cg_to_imu_b),
                         lever_arm_imu_to_antenna_m=tuple(s.lever_imu_to_antenna_b),
                         initial_latitude_deg=s.start_lat_deg)
        aiding = replace(cfg.aiding, geoid_separation_m=s.geoid_sep_m)
        log.info("simulator scenario %s (seed %d): %s; lever arms IMU->CG %s m, IMU->antenna %s m",
                 s.name, s.seed, s.description, vessel.lever_arm_imu_to_cg_m, vessel.lever_arm_imu_to_antenna_m)
        return replace(cfg, vessel=vessel, aiding=aiding)

    def next_block(self) -> tuple[ImuArrays, list[tuple[float, str]]]:
        b = self.sim.next_block(self.block_s)
        return ImuArrays(b.t, b.dtheta, b.dv, b.temperature, b.mag), b.nmea
