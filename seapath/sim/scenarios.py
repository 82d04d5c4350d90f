"""Named simulation scenarios: motion profile, sea state, sensor grade, aiding, lever arms.

Problem: tests, benchmarks, the dataset writer and ``seapath run`` must agree
on a small set of reproducible situations. :data:`SCENARIOS` maps a name to a
frozen :class:`Scenario`; :func:`override` derives variants (ideal sensors,
another seed, duration or GNSS rate) without mutating the registry.

Assumptions: the start point is the CG at mean draught at ``start_h_m`` above
the ellipsoid (mean sea level is treated as the ellipsoid; NMEA altitude above
MSL is written as ``h - geoid_sep_m``). Sensor time starts at ``t0_s`` and maps
to UTC as ``utc = utc_epoch + (t - t0_s)``.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
from dataclasses import dataclass, field
from typing import Any

from seapath.sim.aiding import GnssSpec, HeadingSpec, SpeedLogSpec
from seapath.sim.motion import MotionProfile, Ramp, Turn
from seapath.sim.sensors import GRADES, ImuGrade, MagneticField, TemperatureProfile
from seapath.sim.waves import Harmonic, SeaState, ShipResponse, Vibration

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Scenario:
    """A complete, reproducible simulation set-up (SI units unless the name says otherwise)."""

    name: str
    description: str
    motion: MotionProfile
    imu_grade: ImuGrade = GRADES["factory_calibrated_mems"]
    imu_rate_hz: float = 200.0
    duration_s: float = 600.0
    seed: int = 1
    lever_imu_to_cg_b: Vec3 = (-5.0, -1.0, 3.0)      # IMU to the vessel's CG, as [vessel] lever_arm_imu_to_cg_m
    lever_imu_to_antenna_b: Vec3 = (-10.0, 2.0, -15.0)
    gnss: GnssSpec | None = field(default_factory=GnssSpec)
    heading: HeadingSpec | None = field(default_factory=HeadingSpec)
    gyrocompass: HeadingSpec | None = None
    speed_log: SpeedLogSpec | None = field(default_factory=SpeedLogSpec)
    temperature: TemperatureProfile = field(default_factory=TemperatureProfile)
    magnetic: MagneticField = field(default_factory=MagneticField)
    start_lat_deg: float = 63.44
    start_lon_deg: float = 10.39
    start_h_m: float = 39.87              # CG at mean draught on the sea surface = the geoid
    t0_s: float = 0.0
    utc_epoch: str = "2024-05-14T12:00:00Z"
    geoid_sep_m: float = 39.87

    @property
    def utc_epoch_s(self) -> float:
        """UTC of ``t0_s`` in seconds since 1970-01-01."""
        stamp = _dt.datetime.fromisoformat(self.utc_epoch.replace("Z", "+00:00"))
        if stamp.tzinfo is None:
            stamp = stamp.replace(tzinfo=_dt.timezone.utc)
        return stamp.timestamp()

    @property
    def lever_cg_to_antenna_b(self) -> Vec3:
        """CG to GNSS antenna [m, body]."""
        return tuple(a - c for a, c in zip(self.lever_imu_to_antenna_b, self.lever_imu_to_cg_b))  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly nested dictionary of every parameter."""
        return dataclasses.asdict(self)


_GYROCOMPASS = HeadingSpec(rate_hz=5.0, sigma_deg=0.1, bias_deg=0.2, delay_s=0.5,
                           drift_sigma_deg=0.1, drift_corr_time_s=600.0, talker="HE")

_TRANSIT = Scenario(
    name="transit",
    description="11-12 m/s transit in a moderate bow sea (Hs 2 m, Tp 9 s), two gentle course changes",
    motion=MotionProfile(
        speed_mps=11.0, speed_changes=(Ramp(250.0, 40.0, 1.0),), heading_deg=30.0,
        turns=(Turn(120.0, 25.0, 1.0, 10.0), Turn(390.0, -40.0, 1.5, 10.0)),
        crab_deg=1.0, sea=SeaState(hs_m=2.0, tp_s=9.0, direction_deg=40.0),
        current_n_mps=(0.3, -0.2)),
    gyrocompass=_GYROCOMPASS,
)

_CIRCLE = Scenario(
    name="circle",
    description="10 m/s, 450 deg starboard turn then 360 deg port turn at 3 deg/s, Hs 1.5 m",
    motion=MotionProfile(
        speed_mps=10.0, heading_deg=0.0,
        turns=(Turn(60.0, 450.0, 3.0, 8.0), Turn(300.0, -360.0, 3.0, 8.0)),
        sea=SeaState(hs_m=1.5, tp_s=8.0, direction_deg=20.0)),
)

_DP = Scenario(
    name="dp",
    description="dynamic positioning: zero mean speed, slow drift and yaw oscillation, Hs 2 m, Tp 8 s",
    motion=MotionProfile(
        speed_mps=0.0, heading_deg=120.0,
        harmonics=(Harmonic("surge", 1.0, 240.0, 30.0), Harmonic("sway", 1.5, 300.0, 110.0),
                   Harmonic("yaw", 0.6, 100.0, 0.0)),
        sea=SeaState(hs_m=2.0, tp_s=8.0, direction_deg=60.0),
        current_n_mps=(0.4, 0.3)),
    gyrocompass=_GYROCOMPASS,
)

_FASTCRAFT = Scenario(
    name="fastcraft",
    description="20 m/s fast craft in a short steep sea (Hs 1.5 m, Tp 5 s), tight banked turns, vibration",
    motion=MotionProfile(
        speed_mps=20.0, heading_deg=270.0,
        turns=(Turn(60.0, 60.0, 6.0, 4.0), Turn(120.0, -90.0, 8.0, 4.0), Turn(200.0, 120.0, 6.0, 4.0)),
        crab_gain_s=-0.5, heel_gain_rad_per_mps2=0.05,
        sea=SeaState(hs_m=1.5, tp_s=5.0, direction_deg=20.0),
        response=ShipResponse(length_m=35.0, beam_m=9.0, roll_period_s=5.0, roll_damping=0.15),
        vibration=Vibration(angular_freq_hz=12.0, angular_amplitude_rad=5e-4, yaw_amplitude_rad=2e-4,
                            linear_freq_hz=23.0, linear_accel_mps2=(0.3, 0.3, 0.5))),
    gnss=GnssSpec(rate_hz=10.0),
    heading=HeadingSpec(rate_hz=10.0),
    lever_imu_to_cg_b=(-2.0, -0.5, 1.5),
    lever_imu_to_antenna_b=(-4.0, 1.0, -4.0),
)

_CONING = Scenario(
    name="coning",
    description="ideal sensors, ship at rest in calm water, 10 Hz 0.002 rad machinery coning",
    motion=MotionProfile(vibration=Vibration(angular_freq_hz=10.0, angular_amplitude_rad=0.002)),
    imu_grade=GRADES["ideal"],
    duration_s=120.0,
)

_STATIC = Scenario(
    name="static",
    description="level ship at rest in calm water (alignment and calibration tests)",
    motion=MotionProfile(),
    duration_s=300.0,
)

SCENARIOS: dict[str, Scenario] = {s.name: s for s in (_TRANSIT, _CIRCLE, _DP, _FASTCRAFT, _CONING, _STATIC)}


def get_scenario(scenario: Scenario | str) -> Scenario:
    """The scenario object for a name (or the object itself)."""
    if isinstance(scenario, Scenario):
        return scenario
    try:
        return SCENARIOS[scenario]
    except KeyError:
        raise KeyError(f"unknown scenario {scenario!r}; expected one of {sorted(SCENARIOS)}") from None


def override(scenario: Scenario | str, **changes: Any) -> Scenario:
    """A copy of ``scenario`` with fields replaced.

    Top-level fields by name (``seed=3``, ``duration_s=60``, ``imu_grade="ideal"``
    — a grade may be given by name); nested fields as ``section__field``
    (``gnss__rate_hz=1``, ``motion__sea=None``, ``gnss__outlier_fraction=0.05``).
    """
    scn = get_scenario(scenario)
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for key, value in changes.items():
        if "__" in key:
            section, name = key.split("__", 1)
            nested.setdefault(section, {})[name] = value
        else:
            top[key] = value
    if isinstance(top.get("imu_grade"), str):
        top["imu_grade"] = GRADES[top["imu_grade"]]
    for section, fields in nested.items():
        base = top.get(section, getattr(scn, section))
        if base is None:
            raise ValueError(f"cannot set {sorted(fields)} in {section!r}: it is None in {scn.name!r}")
        top[section] = dataclasses.replace(base, **fields)
    return dataclasses.replace(scn, **top)
