"""The vessel simulator as a block source: IMU arrays, NMEA sentences and truth.

Problem: the live daemon (``seapath run``) and the offline dataset writer need
the same unbounded, reproducible stream of sensor data. :class:`LiveSimulator`
produces it block by block (:class:`SimBlock`): IMU increments as numpy
arrays (ImuSample objects at 200 Hz would be costly), the NMEA-borne sensors
as time-tagged sentences built with :mod:`seapath.io.nmea`, and the truth.

Assumptions:

* IMU epochs are ``t_k = t0 + k / imu_rate_hz`` (k >= 1); each aiding sensor
  has its own grid ``t0 + j / rate_hz`` (j >= 1); an epoch belongs to the block
  whose time interval ``(t_first - dt, t_last]`` contains it.
* GNSS: per fix GGA, RMC, VTG, GST and ZDA (talker of the spec, GN by default)
  at the antenna, ``alt_msl = h - geoid_sep_m``; nothing is sent during an
  outage. Dual-antenna heading is HDT with talker GP, the gyrocompass HDT with
  talker HE, the speed log VBW with talker VD (water speeds; ground fields empty).
* Sentence time tags are the validity times (no transport latency); events
  with equal times keep the order GNSS, heading, gyrocompass, speed log.
* Random streams: one per process, seeded from ``(seed, stream id)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np
from numpy.typing import NDArray

from seapath.fusion import rotation
from seapath.fusion.types import ImuSample
from seapath.io import nmea
from seapath.sim.aiding import GnssBlock, GnssModel, HeadingModel, HeadingSpec, SpeedLogModel
from seapath.sim.imu import ImuTruthGenerator, TruthBlock, offset_lla
from seapath.sim.motion import VesselMotion, point_motion
from seapath.sim.scenarios import Scenario, get_scenario
from seapath.sim.sensors import ImuErrorModel, SensorTruth, draw_sensor_truth

Array = NDArray[np.float64]

STREAMS = ("waves", "sensor_truth", "gyro_gm", "gyro_white", "accel_gm", "accel_white", "mag",
           "gnss_gm", "gnss_white", "gnss_outlier", "heading_noise", "heading_drift",
           "gyrocompass_noise", "gyrocompass_drift", "speed_log")
_FAA_MODE = {1: "A", 2: "D", 4: "R", 5: "F", 6: "E"}


@dataclass(frozen=True)
class SimBlock:
    """One block of simulated sensor data and truth.

    ``t`` (N,) IMU epochs [s]; ``dtheta``/``dv`` (N, 3) measured increments
    [rad, m/s] over ``(t - dt, t]``; ``temperature`` (N,) [deg C]; ``mag`` (N, 3)
    [T]; ``nmea`` time-ordered ``(t, sentence)`` without CR LF; ``truth`` at the
    IMU epochs; ``gnss`` the GNSS fixes of the block (also in ``nmea``);
    ``gyro_bias``/``accel_bias`` (N, 3) the true additive biases in sensor axes
    (rad/s, m/s^2) including temperature terms and drift.
    """

    t: Array
    dtheta: Array
    dv: Array
    temperature: Array
    mag: Array
    nmea: list[tuple[float, str]]
    truth: TruthBlock
    gnss: GnssBlock
    gyro_bias: Array
    accel_bias: Array

    def imu_samples(self) -> list[ImuSample]:
        """The IMU epochs as :class:`~seapath.fusion.types.ImuSample` records (mag in tesla)."""
        return [ImuSample(t, a, b, c, m) for t, a, b, c, m in
                zip(self.t.tolist(), self.dtheta, self.dv, self.temperature.tolist(), self.mag)]


def random_streams(seed: int) -> dict[str, np.random.Generator]:
    """Independent generators, one per random process, each from ``SeedSequence([seed, id])``."""
    return {name: np.random.default_rng(np.random.SeedSequence([int(seed), i])) for i, name in enumerate(STREAMS)}


def _grid(k_a: int, k_b: int, imu_rate_hz: float, rate_hz: float) -> NDArray[np.int64]:
    """Indices j of an aiding grid with epochs in the IMU epoch range (k_a, k_b]."""
    ratio = rate_hz / imu_rate_hz
    j_a = int(np.floor(k_a * ratio + 1e-9))
    j_b = int(np.floor(k_b * ratio + 1e-9))
    return np.arange(j_a + 1, j_b + 1)


class LiveSimulator:
    """Unbounded, block-size independent simulator of one scenario (see the module docstring)."""

    def __init__(self, scenario: Scenario | str = "transit", seed: int | None = None):
        scn = get_scenario(scenario)
        self.scenario = scn
        self.seed = scn.seed if seed is None else int(seed)
        rngs = random_streams(self.seed)
        self.motion = VesselMotion(scn.motion, rngs["waves"])
        start = (np.radians(scn.start_lat_deg), np.radians(scn.start_lon_deg), scn.start_h_m)
        self.imu = ImuTruthGenerator(self.motion, scn.lever_imu_to_cg_b, scn.imu_rate_hz, start, scn.t0_s)
        self.sensor_truth: SensorTruth = draw_sensor_truth(scn.imu_grade, rngs["sensor_truth"])
        self.errors = ImuErrorModel(scn.imu_grade, self.sensor_truth, scn.imu_rate_hz, scn.magnetic, rngs)
        self.gnss = GnssModel(scn.gnss, rngs) if scn.gnss else None
        self.heading = (HeadingModel(scn.heading, rngs["heading_noise"], rngs["heading_drift"])
                        if scn.heading else None)
        self.gyrocompass = (HeadingModel(scn.gyrocompass, rngs["gyrocompass_noise"], rngs["gyrocompass_drift"])
                            if scn.gyrocompass else None)
        self.speed_log = SpeedLogModel(scn.speed_log, rngs["speed_log"]) if scn.speed_log else None
        self.utc0_s = scn.utc_epoch_s

    @property
    def t_s(self) -> float:
        """Sensor time of the last generated IMU epoch."""
        return self.imu.t_s

    def utc_of(self, t: float) -> float:
        """UTC seconds since 1970 of sensor time ``t``."""
        return self.utc0_s + (t - self.scenario.t0_s)

    def next_block(self, duration_s: float) -> SimBlock:
        """The next ``round(duration_s * imu_rate_hz)`` IMU epochs and the aiding data in between."""
        return self.next_samples(int(round(duration_s * self.scenario.imu_rate_hz)))

    def blocks(self, duration_s: float, block_s: float = 10.0) -> Iterator[SimBlock]:
        """Blocks of ``block_s`` until ``duration_s`` of data have been produced."""
        total = int(round(duration_s * self.scenario.imu_rate_hz))
        per = max(1, int(round(block_s * self.scenario.imu_rate_hz)))
        for i in range(0, total, per):
            yield self.next_samples(min(per, total - i))

    def next_samples(self, n: int) -> SimBlock:
        """The next ``n`` IMU epochs (any ``n >= 0``) with all aiding epochs they span."""
        k_a = self.imu.epoch
        truth, dtheta, dv = self.imu.next(n)
        temp = self.scenario.temperature.at(truth.t)
        dth_m, dv_m, bg, ba = self.errors.measure(dtheta, dv, temp)
        C_nb = rotation.euler_to_dcm(truth.euler[:, 0], truth.euler[:, 1], truth.euler[:, 2])
        mag = self.errors.magnetometer(C_nb)
        events: list[tuple[float, int, str]] = []
        gnss = self._gnss(k_a, k_a + n, events)
        for order, (spec, model) in enumerate(((self.scenario.heading, self.heading),
                                               (self.scenario.gyrocompass, self.gyrocompass)), start=1):
            if model is not None and spec is not None:
                self._heading(k_a, k_a + n, spec, model, order, events)
        self._speed_log(k_a, k_a + n, events)
        events.sort(key=lambda e: (e[0], e[1]))
        return SimBlock(truth.t, dth_m, dv_m, temp, mag, [(t, s) for t, _, s in events], truth, gnss, bg, ba)

    def _times(self, k_a: int, k_b: int, rate_hz: float) -> Array:
        j = _grid(k_a, k_b, self.scenario.imu_rate_hz, rate_hz)
        return self.scenario.t0_s + j / rate_hz

    def antenna_truth(self, t: Array) -> tuple[Array, Array, Array, Array]:
        """True antenna (lat, lon, h) and NED velocity at times inside the last block."""
        lat, lon, h = self.imu.position_at(t)
        kin = self.motion.evaluate(t)
        lever_ant = np.asarray(self.scenario.lever_imu_to_antenna_b, dtype=float)
        lat_a, lon_a, h_a = offset_lla(lat, lon, h, kin.C_nb_hull @ lever_ant)
        vel = point_motion(kin, np.asarray(self.scenario.lever_cg_to_antenna_b)).vel_n
        return lat_a, lon_a, h_a, vel

    def _gnss(self, k_a: int, k_b: int, events: list[tuple[float, int, str]]) -> GnssBlock:
        spec = self.scenario.gnss
        if self.gnss is None or spec is None:
            e = np.zeros(0)
            return GnssBlock(e, e, e, e, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool))
        t = self._times(k_a, k_b, spec.rate_hz)
        fix = self.gnss.measure(t, *self.antenna_truth(t))
        for i in range(fix.t.size):
            for s in self._gnss_sentences(fix, i):
                events.append((float(fix.t[i]), 0, s))
        return fix

    def _gnss_sentences(self, fix: GnssBlock, i: int) -> list[str]:
        spec = self.scenario.gnss
        assert spec is not None
        utc = self.utc_of(float(fix.t[i]))
        lat, lon = float(fix.lat[i]), float(fix.lon[i])
        vn, ve, _ = fix.vel_n[i]
        sog, cog = float(np.hypot(vn, ve)), float(np.mod(np.arctan2(ve, vn), 2.0 * np.pi))
        sn, se, sd = (float(x) for x in fix.sigma_ned[i])
        mode, talk = _FAA_MODE.get(spec.quality, "A"), spec.talker
        return [
            nmea.encode_gga(utc, lat, lon, float(fix.h[i]) - self.scenario.geoid_sep_m, self.scenario.geoid_sep_m,
                            spec.quality, spec.nsat, spec.hdop, talker=talk),
            nmea.encode_rmc(utc, lat, lon, sog, cog, True, mode, talker=talk),
            nmea.encode_vtg(cog, sog, mode, talker=talk),
            nmea.encode_gst(utc, float(np.sqrt(sn**2 + se**2)), max(sn, se), min(sn, se), 0.0, sn, se, sd,
                            talker=talk),
            nmea.encode_zda(utc, talker=talk),
        ]

    def _heading(self, k_a: int, k_b: int, spec: HeadingSpec, model: HeadingModel, order: int,
                 events: list[tuple[float, int, str]]) -> None:
        t = self._times(k_a, k_b, spec.rate_hz)
        true = rotation.dcm_to_euler(self.motion.evaluate(t - spec.delay_s).C_nb_hull)[2]
        for ti, hd in zip(t.tolist(), model.measure(true).tolist()):
            events.append((ti, order, nmea.encode_hdt(hd, talker=spec.talker)))

    def _speed_log(self, k_a: int, k_b: int, events: list[tuple[float, int, str]]) -> None:
        spec = self.scenario.speed_log
        if self.speed_log is None or spec is None:
            return
        t = self._times(k_a, k_b, spec.rate_hz)
        kin = self.motion.evaluate(t)
        psi = rotation.dcm_to_euler(kin.C_nb_hull)[2]
        w = kin.water_vel_n
        body = np.stack([np.cos(psi) * w[:, 0] + np.sin(psi) * w[:, 1],
                         -np.sin(psi) * w[:, 0] + np.cos(psi) * w[:, 1]], axis=-1)
        for ti, (lo, tr) in zip(t.tolist(), self.speed_log.measure(body).tolist()):
            events.append((ti, 3, nmea.encode_vbw(lo, tr, True, talker=spec.talker)))
