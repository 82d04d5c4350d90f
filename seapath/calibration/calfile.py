"""Factory calibration files (TOML) -> :class:`~seapath.fusion.calibration.ImuCalibration`.

Format (``config/calibration-identity.toml`` is the identity calibration; the
sensor model is documented in :mod:`seapath.fusion.calibration`)::

    [calibration]
    serial = "SN1234"
    reference_temperature_C = 20.0

    [gyro]                          # rows: sensor axes x, y, z
    bias_rad_per_s = [[b0, b1, b2], ...]        # b1 per K, b2 per K^2
    scale = [[s0, s1, s2], ...]                 # scale error, dimensionless, per K, per K^2
    nonlinearity = [[n2, n3], ...]              # s/rad, s^2/rad^2
    misalignment_rad = [a_xy, a_xz, a_yx, a_yz, a_zx, a_zy]

    [accel]                         # the same keys with bias_m_per_s2, n2 in s^2/m, n3 in s^4/m^2
    [mag]                           # bias_T, n2 per T, n3 per T^2, plus
    hard_iron_T = [hx, hy, hz]      # vessel hard iron, body frame
    soft_iron = [[...], [...], [...]]

Missing sections or keys mean "no error" (identity). Unknown keys are errors.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from seapath.errors import ConfigError
from seapath.fusion.calibration import ImuCalibration, MagCalibration, TriadCalibration

_BIAS_KEY = {"gyro": "bias_rad_per_s", "accel": "bias_m_per_s2", "mag": "bias_T"}
_TRIAD_KEYS = {"scale", "nonlinearity", "misalignment_rad"}


def _triad(name: str, table: dict, t_ref: float, path: Path) -> TriadCalibration:
    allowed = _TRIAD_KEYS | {_BIAS_KEY[name]} | ({"hard_iron_T", "soft_iron"} if name == "mag" else set())
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{path}: [{name}] {key}: unknown key (known: {', '.join(sorted(allowed))})")
    kw = {}
    for key, attr in ((_BIAS_KEY[name], "bias"), ("scale", "scale"), ("nonlinearity", "nonlinearity"),
                      ("misalignment_rad", "angles")):
        if key in table:
            kw[attr] = _array(path, name, key, table[key])
    try:
        return TriadCalibration(t_ref_c=t_ref, **kw)
    except ValueError as e:
        raise ConfigError(f"{path}: [{name}] {e}") from None


def _array(path: Path, section: str, key: str, value: object) -> np.ndarray:
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: [{section}] {key}: expected numbers, found {value!r}") from None


def load_calibration(path: str | Path) -> ImuCalibration:
    """Read a calibration file; errors name the file, section and key."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such calibration file") from None
    except (OSError, UnicodeDecodeError) as e:       # a directory, no permission, not text
        raise ConfigError(f"{p}: cannot read the calibration file ({getattr(e, 'strerror', None) or e})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None
    for section in data:
        if section not in ("calibration", "gyro", "accel", "mag"):
            raise ConfigError(f"{p}: [{section}]: unknown section")
    head = data.get("calibration", {})
    t_ref = float(head.get("reference_temperature_C", 20.0))
    gyro = _triad("gyro", data.get("gyro", {}), t_ref, p)
    accel = _triad("accel", data.get("accel", {}), t_ref, p)
    mag_t = data.get("mag", {})
    mag_triad = _triad("mag", mag_t, t_ref, p)
    try:
        mag = MagCalibration(triad=mag_triad,
                             hard_iron_t=_array(p, "mag", "hard_iron_T", mag_t.get("hard_iron_T", [0.0] * 3)),
                             soft_iron=_array(p, "mag", "soft_iron", mag_t.get("soft_iron", np.eye(3).tolist())))
    except ValueError as e:
        raise ConfigError(f"{p}: [mag] {e}") from None
    return ImuCalibration(serial=str(head.get("serial", p.stem)), gyro=gyro, accel=accel, mag=mag)


def dump_calibration(cal: ImuCalibration) -> str:
    """TOML text of a calibration (the inverse of :func:`load_calibration`)."""
    def rows(a: np.ndarray) -> str:
        return "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in np.atleast_2d(a)) + "]"

    def vec(a: np.ndarray) -> str:
        return "[" + ", ".join(repr(float(x)) for x in a) + "]"

    out = [f'[calibration]\nserial = "{cal.serial}"\nreference_temperature_C = {cal.gyro.t_ref_c!r}\n']
    for name, tri in (("gyro", cal.gyro), ("accel", cal.accel), ("mag", cal.mag.triad)):
        out.append(f"[{name}]\n{_BIAS_KEY[name]} = {rows(tri.bias)}\nscale = {rows(tri.scale)}\n"
                   f"nonlinearity = {rows(tri.nonlinearity)}\nmisalignment_rad = {vec(tri.angles)}\n")
    out[-1] += f"hard_iron_T = {vec(cal.mag.hard_iron_t)}\nsoft_iron = {rows(cal.mag.soft_iron)}\n"
    return "\n".join(out)
