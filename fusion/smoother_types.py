"""The GNSS smoother's configuration and its estimates (:mod:`seapath.fusion.smoother`).

Apart from the factor graph so that the aiding, the daemon's configuration and the tests
can read them without the graph's code; :mod:`seapath.fusion.smoother` re-exports both.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import DEG

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SmootherConfig:
    """Noise densities are continuous-time (per sqrt(s)); sigmas are 1-sigma."""

    lever_imu_to_antenna_b: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lag_s: float = 5.0                                 # 5 s and 10 s give the same online accuracy here
    marginalize_every_s: float = 1.0                  # states leave the window in groups of this span (0: each alone)
    states_per_update: int = 4                        # GNSS states per smoother update, within a slot (see
                                                      # smoother_window.WindowPolicy.hold)
    hold_after_coast_s: float = 20.0                  # every state updated alone this long after an outage
    hold_fix_sigma_min_m: float = 0.1                 # and every state whose fix is better (RTK)
    gyro_noise_rad_sqrt_s: float = 0.15 * DEG / 60.0 * 1.5
    accel_noise_mps_sqrt_s: float = 0.05 / 60.0 * 1.5
    gyro_bias_rw_rad_s_sqrt_s: float = 0.003 * DEG / math.sqrt(300.0)
    accel_bias_rw_mps2_sqrt_s: float = 0.05e-3 * 9.81 / math.sqrt(300.0)
    integration_sigma: float = 1e-3                  # P1: covariance >= 1e-6 keeps ImuFactor determinate
    prior_tilt_rad: float = 2.0 * DEG
    prior_velocity_mps: float = 1.0
    prior_accel_bias_mps2: float = 0.5e-3 * 9.81       # the factory residual (P13: tilt and bias trade off)
    prior_gyro_bias_rad_s: float = 0.02 * DEG
    max_state_interval_s: float = 1.0
    max_imu_gap_s: float = 0.5                        # a longer IMU interval is a gap: not integrated (MRU likewise)
    lever_rate_window_s: float = 0.6                  # low-pass window of the hull rate for w x L (see _hull_rate)
    gate_sigma: float = 6.0
    huber_k: float = 2.0
    position_correlation_s: float = 60.0              # GNSS position error correlation time
    position_sigma_default_m: float = 1.0
    position_sigma_floor_m: float = 0.02
    velocity_sigma_default_mps: float = 0.05          # typical Doppler velocity of a code receiver (RMC/VTG carry none)
    velocity_sigma_floor_mps: float = 0.02
    heading_sigma_default_rad: float = 0.1 * DEG
    heading_sigma_floor_rad: float = 0.01 * DEG
    lagged_every: int = 5                             # delayed output at the first update past every n-th
                                                      # state (1 Hz at 5 Hz GNSS)
    covariance_every: int = 25                        # marginal covariance likewise (7 ms each, P6)
    coast_tilt_factor: bool = False                   # MRU tilt as a measurement of coasting states (off:
                                                      # no gain on either IMU, slower recovery; see ARCHITECTURE)
    coast_tilt_sigma_floor_rad: float = 0.1 * DEG     # what gravity erection achieves in a seaway (benchmarks.mru);
                                                      # the MRU's own sigma is the smoother's right after a reset
    estimate_lever: bool = True                       # the antenna lever arm is a variable of the graph
    lever_prior_sigma_m: float = 0.05                 # around a configured lever arm, per axis (see ARCHITECTURE)
    lever_rw_m_sqrt_s: float = 2e-4                   # its random walk from state to state (a constant: 1.2 cm/h)
    lever_unknown_sigma_m: float = 30.0               # around (0, 0, 0) when none is configured
    lever_disagreement_sigma: float = 4.0             # configured vs estimated: beyond this many sigma
    lever_disagreement_min_m: float = 0.15            # and this far, the configuration is wrong
    lever_move_min_m: float = 0.01                    # or moved this far from its prior, beyond that many
                                                      # sigma of the move (GnssSmoother._lever_counts)
    young_s: float = 60.0                             # a smoother this young since its (re)start: the lever's
                                                      # sigma at every state (move test), its velocity sigma in
                                                      # the velocity gate (GnssSmoother.young)
    lever_known_sigma_m: float = 1.0                  # an unconfigured lever arm is known below this 1-sigma
    max_rejected_fixes: int = 10                      # in a row: the estimate has diverged, restart from GNSS
    warmup_states: int = 25


@dataclass(frozen=True)
class SmootherEstimate:
    """One state: online (just updated) or lagged (about to leave the window)."""

    t: float
    lat: float
    lon: float
    h: float
    C_nb: Array                 # attitude in local NED at (lat, lon)
    vel_n: Array                # local NED
    accel_bias_b: Array
    gyro_bias_b: Array
    cov_att_n: Array | None     # 3x3 attitude covariance in local NED [rad^2] (None if not computed)
    cov_pos_n: Array | None
    lagged: bool = False
    healthy: bool = True        # consistent with the latest GNSS fixes (see GnssSmoother.healthy)
    warm: bool = True           # past the warm-up (unhealthy before it: no fault of the fixes)
    gnss_age_s: float = 0.0     # time since the last accepted fix: > 0 while coasting through an outage
    counts: dict | None = None  # online estimates: the smoother's cumulative counters (fusion.integrity)
    lever_b: Array | None = None        # the estimated IMU-to-antenna lever arm [m, body]
    lever_sigma_m: Array | None = None  # its 1-sigma per axis
