"""Configuration: a typed, frozen schema loaded once from TOML.

Every key carries its unit in its name (``lever_arm_imu_to_cg_m``,
``gyro_arw_deg_per_sqrt_h``). Values are range-checked, unknown sections and keys
are errors that name the section and the key, and conversion to SI happens in
exactly one place (:func:`mru_config`, :func:`heave_params`). The defaults below
are those documented key by key in ``config/seapath.toml``; a config file
overrides any subset of them.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

from seapath.errors import ConfigError
from seapath.fusion import DEG
from seapath.fusion.calibration import ImuCalibration
from seapath.fusion.lever import MotionConfig
from seapath.fusion.mru import MruConfig

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
# keys renamed since they were first written: old files and recordings still load (with a warning)
RENAMED = {("aiding", "magnetic"): "magnetometer"}
log = logging.getLogger(__name__)


def _key(default: Any, lo: float | None = None, hi: float | None = None, choices: tuple | None = None,
         doc: str = "") -> Any:
    meta = {"lo": lo, "hi": hi, "choices": choices, "doc": doc}
    if isinstance(default, (list, tuple, dict)):
        return field(default_factory=lambda d=default: type(d)(d), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class VesselSection:
    name: str = _key("simulated-vessel", doc="vessel name, used in zenoh keys and logs")
    unit: str = _key("mru1", doc="name of this navigation unit")
    lever_arm_imu_to_cg_m: tuple = _key((0.0, 0.0, 0.0), -200.0, 200.0, doc="IMU to vessel CG, body FRD")
    lever_arm_imu_to_antenna_m: tuple = _key((0.0, 0.0, 0.0), -200.0, 200.0,
                                             doc="IMU to GNSS antenna phase centre, body FRD")
    initial_latitude_deg: float = _key(math.nan, -90.0, 90.0, doc="latitude used until GNSS gives one")


@dataclass(frozen=True)
class ImuSection:
    calibration_file: str = _key("", doc="factory calibration file (relative to the config file); empty: identity")
    gyro_arw_deg_per_sqrt_h: float = _key(0.15, 1e-4, 100.0)
    gyro_bias_instability_deg_per_s: float = _key(0.003, 1e-6, 10.0, doc="bias change over the time below")
    gyro_bias_instability_time_s: float = _key(300.0, 1.0, 1e6)
    gyro_turn_on_bias_deg_per_s: float = _key(0.01, 1e-6, 100.0, doc="initial bias uncertainty, 1 sigma")
    accel_vrw_m_per_s_per_sqrt_h: float = _key(0.05, 1e-4, 10.0, doc="accelerometer white noise (datasheet "
                                               "velocity random walk); used by the heave auto mode")
    accel_bias_instability_mg: float = _key(0.05, 1e-5, 100.0, doc="accelerometer bias change over "
                                            "gyro_bias_instability_time_s")
    accel_residual_bias_mg: float = _key(0.5, 1e-4, 100.0, doc="accelerometer bias left after the factory "
                                         "calibration, 1 sigma (the smoother's prior)")
    max_gap_s: float = _key(0.5, 0.001, 60.0, doc="longer gaps in IMU time restart the coning history")


@dataclass(frozen=True)
class MruSection:
    level_time_s: float = _key(10.0, 0.5, 600.0)
    filter_interval_s: float = _key(1.0, 0.05, 10.0)
    tilt_sigma_initial_deg: float = _key(2.0, 0.01, 30.0)
    tilt_noise_floor_deg: float = _key(0.2, 0.001, 10.0)
    tilt_noise_window_s: float = _key(120.0, 1.0, 3600.0)
    tilt_noise_block_s: float = _key(30.0, 2.0, 600.0, doc="the tilt noise is measured by means this long (longer than the longest swell period)")
    unmodelled_speed_mps: float = _key(8.0, 0.0, 100.0, doc="speed assumed in turns without a speed log or GNSS (their tilt noise)")
    speedlog_turn_error: float = _key(0.02, 0.0, 1.0, doc="the speed log's error in turns, a fraction of the speed (their tilt noise)")
    aligned_tilt_sigma_deg: float = _key(0.2, 0.001, 10.0, doc="NOMINAL below this 1-sigma (the seed paper's static requirement)")
    aligned_heading_sigma_deg: float = _key(1.0, 0.001, 180.0)
    gate_sigma: float = _key(5.0, 1.0, 100.0)
    speedlog_derivative_time_s: float = _key(5.0, 0.1, 120.0)


@dataclass(frozen=True)
class AidingSection:
    gnss: bool = _key(True)
    heading: bool = _key(True)
    speedlog: bool = _key(True)
    magnetometer: bool = _key(True)
    heading_sigma_deg: float = _key(0.2, 0.001, 30.0, doc="external heading noise when the sentence has none")
    magnetic_sigma_deg: float = _key(1.0, 0.01, 90.0)
    magnetic_variation_deg: float = _key(math.nan, -180.0, 180.0, doc="east positive; nan: magnetometer unused")
    gnss_timeout_s: float = _key(3.0, 0.1, 600.0)
    dead_reckoning_limit_s: float = _key(600.0, 0.0, 86400.0, doc="DR on speed log + heading at most this long")
    geoid_separation_m: float = _key(math.nan, -200.0, 200.0, doc="for GGA when the GNSS gives none")


@dataclass(frozen=True)
class HeaveSection:
    period_s: float = _key(18.0, 2.0, 60.0, doc="longest wave period held to 5 %; the cut-off is 3.87 times it")
    damping: float = _key(0.9, 0.6, 1.2, doc="damping of the three filter sections")
    auto: bool = _key(True, doc="adapt the period to the sea: least predicted error from the delayed-heave "
                      "spectrum and the accelerometer noise")
    delayed_heave_delay_s: float = _key(150.0, 60.0, 600.0, doc="delay of the two-sided (delayed) heave; "
                                        "periods up to about delay / 5.5 are kept to 1 %")
    divergence_limit_m: float = _key(0.25, 0.01, 10.0, doc="alarm when the RMS of real-time minus delayed "
                                     "heave (60 s window) exceeds this")


@dataclass(frozen=True)
class MonitoringPointSection:
    name: str = _key("", doc="column prefix in the solution file: a letter, then letters, digits or _")
    lever_arm_imu_to_point_m: tuple = _key((0.0, 0.0, 0.0), -200.0, 200.0, doc="IMU to the point, body FRD")


@dataclass(frozen=True)
class SourceSection:
    kind: str = _key("simulator", choices=("simulator",), doc="sensor source of seapath run")
    scenario: str = _key("transit")
    seed: int = _key(1, 0, 2**31 - 1)
    realtime: bool = _key(True, doc="pace the simulator at wall-clock time")
    speedup: float = _key(1.0, 0.01, 10000.0, doc="with realtime: simulated seconds per wall second")


_PARITY = ("none", "even", "odd", "mark", "space")
_FLOW = ("none", "rtscts", "xonxoff")


@dataclass(frozen=True)
class InputSection:
    name: str = _key("", doc="name in logs, health and the recording; empty: kind-role-index")
    kind: str = _key("serial", choices=("serial", "udp", "tcp_client", "tcp_server", "file"))
    role: str = _key("gnss", choices=("imu", "gnss", "heading", "speedlog", "magnetometer"))
    protocol: str = _key("auto", choices=("auto", "nmea", "imu_frame"),
                         doc="auto: imu_frame for imu/magnetometer, nmea otherwise")
    path: str = _key("", doc="serial device (e.g. /dev/serial/by-id/...) or file")
    baud: int = _key(115200, 50, 4000000, doc="serial")
    data_bits: int = _key(8, 5, 8, doc="serial")
    parity: str = _key("none", choices=_PARITY, doc="serial")
    stop_bits: int = _key(1, 1, 2, doc="serial")
    flow_control: str = _key("none", choices=_FLOW, doc="serial")
    pps_line: str = _key("none", choices=("none", "dcd", "cts", "dsr", "ri"),
                         doc="serial gnss: modem line wired to the receiver's 1PPS")
    pps_edge: str = _key("rising", choices=("rising", "falling"), doc="edge that marks the UTC second")
    address: str = _key("127.0.0.1", doc="tcp_client: sensor host; udp, tcp_server: bind address")
    port: int = _key(0, 0, 65535, doc="udp, tcp_client, tcp_server")
    multicast_group: str = _key("", doc="udp: join this multicast group (e.g. 239.192.0.4 for -450 NAVD)")
    multicast_interface: str = _key("127.0.0.1", doc="udp multicast: address of the interface to join on")
    follow: bool = _key(False, doc="file: wait for more data at the end (tail -f)")
    rate_bytes_per_s: float = _key(0.0, 0.0, 1e9, doc="file: pace the reading; 0: as fast as the queue takes")
    reconnect_interval_s: float = _key(0.25, 0.05, 60.0, doc="serial, tcp_client: retry period after an error")
    queue_chunks: int = _key(4096, 16, 1000000, doc="bounded queue between reader thread and loop")


@dataclass(frozen=True)
class RecordingSection:
    enabled: bool = _key(True, doc="record every configured input raw under [log] directory")
    max_file_bytes: int = _key(64 * 2**20, 4096, 2**40, doc="rotate the recording file at this size")
    max_total_bytes: int = _key(2 * 2**30, 8192, 2**50,
                                doc="oldest recording files are deleted beyond this total")
    flush_interval_s: float = _key(1.0, 0.05, 1.0, doc="write to disk at least this often")
    max_buffer_bytes: int = _key(16 * 2**20, 4096, 2**34,
                                 doc="memory held while the disk is slow; beyond it data is dropped")


@dataclass(frozen=True)
class OutputSection:
    kind: str = _key("stdout", choices=("stdout", "file", "udp", "serial", "tcp_server", "iec450"))
    telegrams: tuple = _key(("GGA", "RMC", "VTG", "HDT", "ZDA", "PSXN20", "PSXN23"))
    rate_hz: float = _key(20.0, 0.01, 200.0)
    low_rate_telegrams: tuple = _key((), doc="telegrams sent at low_rate_hz instead of rate_hz")
    low_rate_hz: float = _key(1.0, 0.01, 200.0)
    talker: str = _key("IN")
    invalid_data: str = _key("flag", choices=("flag", "omit"),
                             doc="flag: send each telegram's invalid form; omit: send nothing")
    roll_definition: str = _key("tss", choices=("tss", "euler"),
                                doc="TSS1, EM1000, EM3000 roll: tss = asin(sin roll cos pitch)")
    pashr_heave_positive: str = _key("up", choices=("up", "down"), doc="PASHR heave sign (undocumented)")
    path: str = _key("", doc="file outputs; serial device")
    address: str = _key("127.0.0.1", doc="udp: destination; tcp_server: bind address")
    port: int = _key(0, 0, 65535)
    broadcast: bool = _key(False, doc="udp: allow a broadcast destination address")
    baud: int = _key(115200, 50, 4000000, doc="serial")
    data_bits: int = _key(8, 5, 8, doc="serial")
    parity: str = _key("none", choices=_PARITY, doc="serial")
    stop_bits: int = _key(1, 1, 2, doc="serial")
    flow_control: str = _key("none", choices=_FLOW, doc="serial")
    queue_telegrams: int = _key(1000, 1, 1000000, doc="serial: telegrams held while the line is slow")
    max_clients: int = _key(16, 1, 1024, doc="tcp_server")
    client_buffer_bytes: int = _key(65536, 256, 2**30,
                                    doc="tcp_server: a client further behind than this is dropped")
    sfi: str = _key("IN0001", doc="iec450: System Function ID in the TAG block s:")
    iec450_group: str = _key("", doc="iec450: force one transmission group (e.g. NAVD); empty: by talker")
    multicast_interface: str = _key("127.0.0.1", doc="iec450: address of the -450 network interface")
    multicast_ttl: int = _key(1, 0, 255, doc="iec450")


@dataclass(frozen=True)
class LogSection:
    directory: str = _key("logs")
    level: str = _key("INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    status_interval_s: float = _key(1.0, 0.1, 3600.0)
    solution_file: bool = _key(True, doc="write the solution CSV next to the raw recording")
    file_max_bytes: int = _key(10 * 2**20, 0, 2**40, doc="rotate <directory>/seapath.log at this size; "
                               "0: never (logrotate alone rotates it)")
    file_backups: int = _key(5, 1, 1000, doc="rotated log files kept: seapath.log.1 ... seapath.log.<n>")


@dataclass(frozen=True)
class HealthSection:
    imu_invalid_after_s: float = _key(0.05, 0.01, 10.0, doc="no IMU sample for this long: outputs invalid "
                                      "(degraded after 60 % of it)")
    gnss_degraded_after_s: float = _key(1.5, 0.1, 600.0, doc="no accepted GNSS fix for this long: degraded")
    gnss_invalid_after_s: float = _key(10.0, 0.2, 3600.0, doc="... invalid (position coasts on the IMU)")
    heading_degraded_after_s: float = _key(2.0, 0.1, 600.0, doc="external heading (HDT/THS) late: degraded")
    heading_invalid_after_s: float = _key(10.0, 0.2, 3600.0)
    speedlog_degraded_after_s: float = _key(5.0, 0.1, 600.0)
    speedlog_invalid_after_s: float = _key(30.0, 0.2, 3600.0)


@dataclass(frozen=True)
class SmootherSection:
    enabled: bool = _key(True, doc="GNSS factor-graph smoother (needs GNSS aiding)")
    lag_s: float = _key(5.0, 1.0, 120.0, doc="fixed lag; the delayed output is smoothed over it")
    noise_inflation: float = _key(1.5, 1.0, 10.0, doc="factor on the IMU white-noise densities")
    gate_sigma: float = _key(6.0, 2.0, 100.0, doc="innovation gate for fixes, velocities, headings")
    huber_k: float = _key(2.0, 0.5, 20.0, doc="Huber kernel threshold on the whitened error")
    gnss_position_correlation_s: float = _key(60.0, 0.0, 3600.0, doc="GNSS position error correlation time; "
                                              "fixes are de-weighted by sqrt(2 tau rate)")
    result_wait_ms: float = _key(0.0, 0.0, 1000.0, doc="live: how long the loop waits for the smoother process's "
                                 "answer after writing the telegrams; 0: never, the answer is applied at the "
                                 "first step after it comes (counted late_results; a recording then replays "
                                 "slightly differently)")
    result_wait_yields: bool = _key(True, doc="live: the next IMU sample ends that wait early, so that it never "
                                    "waits behind the smoother; false: always wait up to result_wait_ms (with a "
                                    "long wait a recording replays to the same bytes)")


@dataclass(frozen=True)
class ZenohSection:
    enabled: bool = _key(True, doc="publish on zenoh (a failure to open is logged and retried, never fatal)")
    key_prefix: str = _key("seapath", doc="keys are <key_prefix>/<vessel name>/<unit>/attitude|nav|status|...")
    listen_address: str = _key("127.0.0.1", doc="peer mode listens on tcp/<address>:<port>; loopback: "
                               "nothing leaves the machine")
    listen_port: int = _key(7448, 0, 65535, doc="0: do not listen (only connect_endpoints)")
    connect_endpoints: tuple = _key((), doc="zenoh endpoints to connect to, e.g. tcp/127.0.0.1:7447 (a router)")
    multicast_scouting: bool = _key(False, doc="zenoh multicast scouting (off: only explicit endpoints)")
    config_json5: str = _key("", doc="zenoh's own configuration (JSON5 text: router endpoints, TLS, access "
                             "control); when set it replaces the four keys above (config/examples/zenoh_router.toml)")
    attitude_rate_hz: float = _key(200.0, 0.1, 200.0, doc="attitude publications; at or above the IMU "
                                   "rate every sample")
    nav_rate_hz: float = _key(10.0, 0.1, 50.0, doc="position and velocity publications")
    status_rate_hz: float = _key(1.0, 0.05, 10.0, doc="status publications")
    queue_blocks: int = _key(64, 2, 100000, doc="blocks held for the publisher thread; beyond it dropped")
    retry_interval_s: float = _key(5.0, 0.1, 3600.0, doc="retry period after a zenoh failure")


@dataclass(frozen=True)
class SchedulingSection:
    realtime_priority: int = _key(0, 0, 99, doc="Linux SCHED_FIFO priority of the 200 Hz loop and the IMU "
                                  "input's reader thread; 0: normal scheduling. Needs CAP_SYS_NICE or "
                                  "LimitRTPRIO (config/systemd/seapath.service); refused: logged once, the "
                                  "daemon runs on at normal priority")
    realtime_cpu: int = _key(-1, -1, 4095, doc="the CPU that the loop and the IMU reader run on, and the "
                             "smoother process not (on two cores: the other one); -1: any CPU, as the "
                             "kernel chooses")
    cpu_wake_latency_us: int = _key(-1, -1, 100_000, doc="limit on the CPUs' wake-up latency held through "
                                    "/dev/cpu_dma_latency while the daemon runs (PM QoS; the kernel drops it "
                                    "when the process ends, kill -9 included); 0: idle CPUs poll instead of "
                                    "halting, so each sample finds a warm CPU, at the cost of cores that spin; "
                                    "-1: the kernel's idle states. Needs write access to the device (root or a "
                                    "udev rule, docs/INSTALL.md); refused: logged once, the daemon runs on")


@dataclass(frozen=True)
class Config:
    vessel: VesselSection = field(default_factory=VesselSection)
    imu: ImuSection = field(default_factory=ImuSection)
    mru: MruSection = field(default_factory=MruSection)
    aiding: AidingSection = field(default_factory=AidingSection)
    heave: HeaveSection = field(default_factory=HeaveSection)
    smoother: SmootherSection = field(default_factory=SmootherSection)
    source: SourceSection = field(default_factory=SourceSection)
    input: tuple = field(default_factory=tuple)
    recording: RecordingSection = field(default_factory=RecordingSection)
    output: tuple = field(default_factory=lambda: (OutputSection(),))
    log: LogSection = field(default_factory=LogSection)
    health: HealthSection = field(default_factory=HealthSection)
    monitoring_point: tuple = field(default_factory=tuple)
    zenoh: ZenohSection = field(default_factory=ZenohSection)
    scheduling: SchedulingSection = field(default_factory=SchedulingSection)
    path: str = ""


_SECTIONS = {f.name: f for f in dataclasses.fields(Config) if f.name != "path"}
_SECTION_TYPES = {"vessel": VesselSection, "imu": ImuSection, "mru": MruSection, "aiding": AidingSection,
                  "heave": HeaveSection, "smoother": SmootherSection, "source": SourceSection, "output": OutputSection, "log": LogSection,
                  "health": HealthSection,
                  "monitoring_point": MonitoringPointSection, "input": InputSection,
                  "recording": RecordingSection, "zenoh": ZenohSection, "scheduling": SchedulingSection}
_ARRAYS = ("input", "output")
MAX_MONITORING_POINTS = 4
_RESERVED_POINT_NAMES = ("cg", "imu")


def _convert(section: str, key: str, value: Any, f: dataclasses.Field, typ: Any) -> Any:
    where = f"[{section}] {key}"
    meta = f.metadata
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, found {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, found {value!r}")
        return _range(where, value, meta)
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, found {value!r}")
        return _range(where, float(value), meta, allow_nan=isinstance(f.default, float) and math.isnan(f.default))
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, found {value!r}")
        if meta.get("choices") and value not in meta["choices"]:
            raise ConfigError(f"{where}: expected one of {', '.join(meta['choices'])}, found {value!r}")
        return value
    if typ is tuple:
        return _tuple(where, value, f, meta)
    raise ConfigError(f"{where}: unsupported type")  # pragma: no cover


def _range(where: str, value: float, meta: dict, allow_nan: bool = False) -> float:
    if isinstance(value, float) and math.isnan(value) and allow_nan:
        return value                      # nan means "not set" for the keys whose default is nan
    if not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, found {value!r}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(f"{where}: expected a value in [{lo}, {hi}], found {value!r}")
    return value


def _tuple(where: str, value: Any, f: dataclasses.Field, meta: dict) -> tuple:
    default = f.default_factory()  # type: ignore[misc]
    if not isinstance(value, list):
        raise ConfigError(f"{where}: expected a list, found {value!r}")
    if default and isinstance(default[0], float):
        if len(value) != len(default) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                 for v in value):
            raise ConfigError(f"{where}: expected a list of {len(default)} numbers, found {value!r}")
        return tuple(_range(where, float(v), meta) for v in value)
    if not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where}: expected a list of strings, found {value!r}")
    return tuple(value)


def _array_label(name: str, index: int, table: Any) -> str:
    """``input #2 "gnss"``: which of several ``[[input]]``/``[[output]]`` tables an error is in."""
    label = f"{name} #{index + 1}"
    if isinstance(table, dict) and isinstance(table.get("name"), str) and table["name"]:
        label += f' "{table["name"]}"'
    return label


def _section(name: str, table: Any, cls: type) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"[{name}]: expected a table, found {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = get_type_hints(cls)
    values = {}
    for key, value in table.items():
        if (name, key) in RENAMED and RENAMED[name, key] not in table:
            log.warning("[%s] %s: renamed %s; read as that", name, key, RENAMED[name, key])
            key = RENAMED[name, key]
        if key not in fields:
            raise ConfigError(f"[{name}] {key}: unknown key (known: {', '.join(fields)})")
        values[key] = _convert(name, key, value, fields[key], hints[key])
    return cls(**values)


def from_dict(data: dict, path: str = "") -> Config:
    """Validate a parsed TOML document against the schema."""
    sections: dict[str, Any] = {}
    for name, table in data.items():
        if name not in _SECTIONS:
            raise ConfigError(f"[{name}]: unknown section (known: {', '.join(_SECTIONS)})")
        if name in _ARRAYS:
            tables = table if isinstance(table, list) else [table]
            sections[name] = tuple(_section(_array_label(name, i, t), t, _SECTION_TYPES[name])
                                   for i, t in enumerate(tables))
        elif name == "monitoring_point":
            sections[name] = _monitoring_points(table)
        else:
            sections[name] = _section(name, table, _SECTION_TYPES[name])
    return Config(path=path, **sections)


def _monitoring_points(table: Any) -> tuple:
    """``[[monitoring_point]]`` tables: at most four, each with a distinct, column-safe name."""
    tables = table if isinstance(table, list) else [table]
    if len(tables) > MAX_MONITORING_POINTS:
        raise ConfigError(f"[[monitoring_point]]: expected at most {MAX_MONITORING_POINTS}, found {len(tables)}")
    points = tuple(_section("monitoring_point", t, MonitoringPointSection) for t in tables)
    seen: set[str] = set()
    for p in points:
        ok = p.name[:1].isascii() and p.name[:1].isalpha() and all(c.isascii() and (c.isalnum() or c == "_")
                                                                     for c in p.name)
        if not ok or p.name.lower() in _RESERVED_POINT_NAMES or p.name in seen:
            raise ConfigError(f"[[monitoring_point]] name: expected a distinct name of letters, digits and _ "
                              f"starting with a letter, not {', '.join(_RESERVED_POINT_NAMES)}; found {p.name!r}")
        seen.add(p.name)
    return points


def load(path: str | Path | None) -> Config:
    """Load and validate a TOML file; ``None`` gives the built-in defaults."""
    if path is None:
        return Config()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such configuration file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None
    try:
        return from_dict(data, str(p))
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None


def effective(cfg: Config) -> dict:
    """The effective configuration as plain data (for the log and the zenoh config query)."""
    return dataclasses.asdict(cfg)


def smoother_cpus(cfg: Config) -> frozenset[int] | None:
    """The CPUs of the smoother process: all this process may use but ``[scheduling] realtime_cpu``."""
    cpu = cfg.scheduling.realtime_cpu
    if cpu < 0 or not hasattr(os, "sched_getaffinity"):
        return None
    others = frozenset(os.sched_getaffinity(0)) - {cpu}
    return others or None


def calibration_path(cfg: Config) -> Path | None:
    """The calibration file named by ``[imu] calibration_file``, resolved against the config file."""
    name = cfg.imu.calibration_file
    if not name:
        return None
    p = Path(name)
    if not p.is_absolute():
        base = Path(cfg.path).parent if cfg.path else CONFIG_DIR
        p = base / p
    return p


def mru_config(cfg: Config, calibration: Any = None) -> Any:
    """The MRU core's configuration in SI units (the one place where units are converted)."""

    imu, mru, aid = cfg.imu, cfg.mru, cfg.aiding
    return MruConfig(
        calibration=calibration if calibration is not None else ImuCalibration(),
        lever_imu_to_cg_b=tuple(cfg.vessel.lever_arm_imu_to_cg_m),
        latitude_rad=cfg.vessel.initial_latitude_deg * DEG,
        gyro_arw_rad_sqrt_s=imu.gyro_arw_deg_per_sqrt_h * DEG / 60.0,
        gyro_bias_rw_rad_s_sqrt_s=imu.gyro_bias_instability_deg_per_s * DEG / math.sqrt(imu.gyro_bias_instability_time_s),
        gyro_bias_sigma0_rad_s=imu.gyro_turn_on_bias_deg_per_s * DEG,
        level_time_s=mru.level_time_s,
        kf_interval_s=mru.filter_interval_s,
        tilt_sigma0_rad=mru.tilt_sigma_initial_deg * DEG,
        tilt_noise_floor_rad=mru.tilt_noise_floor_deg * DEG,
        tilt_noise_window_s=mru.tilt_noise_window_s,
        tilt_noise_block_s=mru.tilt_noise_block_s,
        unmodelled_speed_mps=mru.unmodelled_speed_mps,
        speedlog_turn_error=mru.speedlog_turn_error,
        heading_sigma_rad=aid.heading_sigma_deg * DEG,
        magnetic_sigma_rad=aid.magnetic_sigma_deg * DEG,
        magnetic_variation_rad=aid.magnetic_variation_deg * DEG,
        use_heading=aid.heading,
        use_magnetometer=aid.magnetometer,
        use_speedlog=aid.speedlog,
        aligned_tilt_sigma_rad=mru.aligned_tilt_sigma_deg * DEG,
        aligned_heading_sigma_rad=mru.aligned_heading_sigma_deg * DEG,
        gate_sigma=mru.gate_sigma,
        max_gap_s=imu.max_gap_s,
        speedlog_derivative_tau_s=mru.speedlog_derivative_time_s,
    )


def motion_config(cfg: Config) -> Any:
    """Configuration of the surge/sway, delayed-heave and monitoring-point engine, in SI units."""

    h = cfg.heave
    points = (("cg", tuple(cfg.vessel.lever_arm_imu_to_cg_m)),
              *((p.name, tuple(p.lever_arm_imu_to_point_m)) for p in cfg.monitoring_point))
    return MotionConfig(period_s=h.period_s, damping=h.damping, auto=h.auto,
                        accel_vrw_mps_sqrt_s=cfg.imu.accel_vrw_m_per_s_per_sqrt_h / 60.0,
                        delay_s=h.delayed_heave_delay_s, divergence_limit_m=h.divergence_limit_m, points=points)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return str(v)


def default_toml() -> str:
    """The documented default configuration (``config/seapath.toml`` is this text)."""
    out = ["# seapath default configuration: every key, its default and its unit (in the key name).",
           "# Generated by seapath.config.default_toml(); tests check that the two agree.",
           "# A config file overrides any subset; unknown sections and keys are errors.", ""]
    defaults = Config()
    for name, f in _SECTIONS.items():
        cls = _SECTION_TYPES[name]
        value = getattr(defaults, name)
        listed = name in ("output", "monitoring_point", "input")
        inst = (value[0] if value else cls()) if listed else value
        lead = "" if inst is value or value else "# "       # an empty list: a commented example
        if lead and name == "input":
            out.append("# Sensor inputs: none by default (then the [source] simulator runs); "
                       "each a table like this one:")
        elif lead:
            out.append(f"# Up to {MAX_MONITORING_POINTS} points (for example a transducer or a crane tip), "
                       "each a table like this one:")
        out.append(lead + (f"[[{name}]]" if listed else f"[{name}]"))
        for fld in dataclasses.fields(cls):
            meta = fld.metadata
            notes = [meta["doc"]] if meta.get("doc") else []
            if meta.get("lo") is not None:
                notes.append(f"range [{meta['lo']}, {meta['hi']}]")
            if meta.get("choices"):
                notes.append("one of " + ", ".join(meta["choices"]))
            comment = f"    # {'; '.join(notes)}" if notes else ""
            out.append(f"{lead}{fld.name} = {_toml_value(getattr(inst, fld.name))}{comment}")
        out.append("")
    return "\n".join(out)
