"""Replay text readers: the real gnss_imu_drive dataset, and small bad files naming file and line."""
from __future__ import annotations

import io
import math
import time
from pathlib import Path

import numpy as np
import pytest

from seapath.io.errors import InputFormatError
from seapath.fusion.types import GnssFix, GnssVelocity, ImuSample
from seapath.io.nmea import encode_gga, encode_hdt, encode_vtg
from seapath.io.nmea_in import NmeaDecoder
from seapath.io.nmea_records import Decoded
from seapath.io.textfiles import (decode_nmea_log, iter_nmea_log, read_gnss_positions,
                                  read_gnss_velocities, read_imu)

DATA = Path("/work/shared/datasets/gnss_imu_drive")
needs_data = pytest.mark.skipif(not (DATA / "imu.txt").exists(), reason="dataset not present")
IMU7 = "243261.739 -5.5e-05 -2.5e-04 -3.1e-05 -1.1e-02 3.0e-03 -9.78e-02\n"


def write(tmp_path: Path, text: str, name: str = "f.txt") -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode("latin-1"))
    return path


def error_of(reader, path: Path) -> InputFormatError:
    with pytest.raises(InputFormatError) as info:
        reader(path)
    assert isinstance(info.value, ValueError)
    assert info.value.source == str(path)
    assert str(info.value).startswith(f"{path}:{info.value.line}: ")
    return info.value


# ---------------------------------------------------------------- the real dataset

@needs_data
def test_real_imu_file_loads_fast() -> None:
    start = time.perf_counter()
    imu = read_imu(DATA / "imu.txt")
    elapsed = time.perf_counter() - start
    assert elapsed < 2.0, f"imu.txt took {elapsed:.2f} s"
    assert len(imu) == 54857 and imu.dtheta.shape == (54857, 3) and imu.dv.shape == (54857, 3)
    assert imu.t[0] == 243261.739 and imu.t[-1] == pytest.approx(243810.460, abs=1e-3)
    assert imu.dtheta[0, 0] == -5.586646177e-05 and imu.dv[0, 2] == -9.780018014e-02
    assert np.all(np.diff(imu.t) > 0) and imu.warnings == ()
    assert np.isnan(imu.temperature).all() and np.isnan(imu.mag).all()
    assert not imu.t.flags.writeable
    first = next(imu.samples())
    assert isinstance(first, ImuSample) and first.t == imu.t[0]
    # static start: specific force about -g on body z (FRD)
    assert np.mean(imu.dv[:1000, 2]) / np.mean(np.diff(imu.t[:1001])) == pytest.approx(-9.86, abs=0.05)


@needs_data
def test_real_gnss_files() -> None:
    pos = read_gnss_positions(DATA / "gnss.txt")
    vel = read_gnss_velocities(DATA / "gnss_vel.txt")
    assert len(pos) == len(vel) == 2197
    assert pos.lat[0] == pytest.approx(math.radians(40.0966268)) and pos.h[0] == 1601.474
    assert pos.lon[0] == pytest.approx(math.radians(-105.1474483))
    fixes = pos.fixes()
    assert isinstance(fixes[0], GnssFix) and fixes[0].sigma_n == 0.0099 and fixes[0].t == 243258.499
    vels = vel.velocities()
    assert isinstance(vels[0], GnssVelocity) and vels[0].vel_n.tolist() == [0.01, -0.002, -0.009]
    assert np.array_equal(vel.t, pos.t)


# ---------------------------------------------------------------- IMU format

def test_imu_optional_columns_comments_blank_lines_and_crlf(tmp_path: Path) -> None:
    text = ("# header\r\n\r\n"
            "1.00 0.1 0.2 0.3 1 2 3 25.5 15000 -2000 45000\r\n"
            "   # a comment in the middle\n"
            "1.01 0.1 0.2 0.3 1 2 3 25.6 15001 -2001 45001\n\n")
    imu = read_imu(write(tmp_path, text))
    assert imu.t.tolist() == [1.0, 1.01]
    assert imu.temperature.tolist() == [25.5, 25.6]
    assert imu.mag[0] == pytest.approx([15000e-9, -2000e-9, 45000e-9])      # nT -> T
    assert next(imu.samples()).mag[2] == pytest.approx(45e-6)


def test_imu_fast_reader_gives_the_careful_readers_bits(tmp_path: Path, monkeypatch) -> None:
    """numpy's C reader takes the plain files; what it could read otherwise goes the careful way."""
    from seapath.io import textfiles
    rng = np.random.default_rng(3)
    rows = [f"{1 + 0.005 * i:.6f} " + " ".join(f"{x:.9e}" for x in rng.normal(size=10) * 0.01) for i in range(300)]
    text = "# scenario=x columns: t dtheta_x ...\r\n" + "\r\n".join(rows[:150]) + "\n  # mid\n\n" + "\n".join(rows[150:])
    path = write(tmp_path, text)
    assert textfiles._fast_values(path.read_bytes(), textfiles._IMU_SPEC) is not None
    fast = read_imu(path)
    monkeypatch.setattr(textfiles, "_fast_values", lambda blob, spec: None)
    careful = read_imu(path)
    for name in ("t", "dtheta", "dv", "temperature", "mag"):
        assert np.array_equal(getattr(fast, name), getattr(careful, name)), name
    monkeypatch.undo()
    # float() and numpy's parser differ on these, or the careful path has the message
    for odd in (IMU7 + "243261.749\xa01 2 3 4 5 6\n", IMU7 + "243261.749 1 2 3 4 5 6 # x\n",
                IMU7 + "243261.749 1 2 3 4 1_0 6\n"):
        assert textfiles._fast_values(odd.encode("latin-1"), textfiles._IMU_SPEC) is None
    err = error_of(read_imu, write(tmp_path, IMU7 + "243261.749 \xa01 2 3 4 5 6\n", "nbsp.txt"))
    assert err.line == 2 and "expected a number" in str(err)


def test_imu_wrong_column_count(tmp_path: Path) -> None:
    path = write(tmp_path, "# t ...\n" + IMU7 + "243261.749 1 2 3 4\n")
    err = error_of(read_imu, path)
    assert err.line == 3
    assert "expected 7 or 11 numeric columns (t dtheta_x dtheta_y dtheta_z dv_x dv_y dv_z " \
           "[temperature_C mag_x mag_y mag_z]), found 5" in str(err)
    assert err.raw == b"243261.749 1 2 3 4"


def test_imu_mixed_7_and_11_columns(tmp_path: Path) -> None:
    path = write(tmp_path, IMU7 + "243261.749 1 2 3 4 5 6 20 1 2 3\n")
    err = error_of(read_imu, path)
    assert err.line == 2 and "expected 7 columns as on line 1, found 11" in str(err)


def test_imu_text_in_a_numeric_column(tmp_path: Path) -> None:
    path = write(tmp_path, IMU7 + "\n# c\n243261.749 1 2 abc 4 5 6\n")
    err = error_of(read_imu, path)
    assert err.line == 4 and "column 4 (dtheta_z): expected a number, found 'abc'" in str(err)
    err = error_of(read_imu, write(tmp_path, IMU7 + "243261.749 1 2 1_0 4 5 6\n", "u.txt"))
    assert err.line == 2 and "found '1_0'" in str(err)


@pytest.mark.parametrize("bad", ["nan", "inf", "-Infinity"])
def test_imu_non_finite(tmp_path: Path, bad: str) -> None:
    path = write(tmp_path, IMU7 + f"243261.749 1 2 3 4 {bad} 6\n")
    err = error_of(read_imu, path)
    assert err.line == 2 and "column 6 (dv_y): expected a finite number" in str(err)


@pytest.mark.parametrize("row", ["243261.749 1e300 0 0 0 0 -0.05", "243261.749 0 0 0 0 0 -10.0",
                                 "1e300 0 0 0 0 0 -0.05"])
def test_imu_beyond_any_sensor(tmp_path: Path, row: str) -> None:
    """A finite but impossible increment (gtsam found the system indeterminate) or time
    (the processor tried to cut 1e300 s into 0.25 s pieces) stops the replay at its line."""
    err = error_of(read_imu, write(tmp_path, IMU7 + row + "\n"))
    assert err.line == 2 and ("beyond what an IMU can give over 0.01 s" in str(err)
                              or "expected a time within +-1e+10 s" in str(err)), str(err)


@pytest.mark.parametrize("t2", ["243261.700", "243261.739"])
def test_imu_time_backwards_or_duplicated(tmp_path: Path, t2: str) -> None:
    path = write(tmp_path, "#\n" + IMU7 + f"{t2} 1 2 3 4 5 6\n")
    err = error_of(read_imu, path)
    assert err.line == 3 and "expected time to increase" in str(err) and "on line 2" in str(err)


def test_imu_forward_jump_is_a_warning(tmp_path: Path) -> None:
    imu = read_imu(write(tmp_path, IMU7 + "243262.739 1 2 3 4 5 6\n"), max_gap_s=0.1)
    assert len(imu) == 2 and len(imu.warnings) == 1
    assert "f.txt:2: time jumps forward 1.000 s" in imu.warnings[0]


def test_empty_and_missing_files(tmp_path: Path) -> None:
    """A file without data is a mistake, not an empty run (a replay of one exited 0)."""
    for text, why in (("", "an empty file"), ("\n\n", "an empty file"), ("# only a comment\n", "only comments")):
        for reader in (read_imu, read_gnss_positions, read_gnss_velocities):
            with pytest.raises(InputFormatError, match=f"no data lines \\({why}\\)"):
                reader(write(tmp_path, text))
        with pytest.raises(InputFormatError, match=f"no data lines \\({why}\\)"):
            list(iter_nmea_log(write(tmp_path, text)))
    with pytest.raises(InputFormatError, match="cannot read file"):
        read_imu(tmp_path / "absent.txt")


def test_cr_only_line_ends_and_a_byte_order_mark(tmp_path: Path) -> None:
    lines = ["# t dtheta dv", "0.01 0 0 0 0 0 -0.098", "0.02 0 0 0 0 0 -0.098", "0.03 0 0 0 0 0 -0.098"]
    for raw in ("\r".join(lines).encode(), b"\xef\xbb\xbf" + "\n".join(lines).encode(),
                b"\xef\xbb\xbf" + "\r\n".join(lines).encode()):
        path = tmp_path / "imu.txt"
        path.write_bytes(raw)
        assert list(read_imu(path).t) == [0.01, 0.02, 0.03]
    bad = "\r".join(lines[:3] + ["0.02 0 0 0 0 0 -0.098"])       # line numbers count CR-only ends
    with pytest.raises(InputFormatError, match=r"f.txt:4: expected time to increase"):
        read_imu(write(tmp_path, bad))
    log = ["# t sentence", "1.0 $GPHDT,10.0,T*0C", "2.0 $GPHDT,11.0,T*0D"]
    for raw in ("\r".join(log).encode(), b"\xef\xbb\xbf" + "\n".join(log).encode()):
        path = tmp_path / "nmea.txt"
        path.write_bytes(raw)
        assert [t for t, _ in iter_nmea_log(path)] == [1.0, 2.0]
        assert [s for _, s in iter_nmea_log(path)][1] == "$GPHDT,11.0,T*0D"


# ---------------------------------------------------------------- GNSS formats

def test_gnss_position_checks(tmp_path: Path) -> None:
    good = "10.0 40.0 -105.0 1600.0 0.01 0.01 0.02\n"
    err = error_of(read_gnss_positions, write(tmp_path, good + "10.25 91.0 -105.0 1600 0.01 0.01 0.02\n"))
    assert err.line == 2 and "column 2 (lat_deg): expected a value in [-89.9, 89.9], found 91.0" in str(err)
    err = error_of(read_gnss_positions, write(tmp_path, good + "10.25 40 -105 1600 -0.01 0.01 0.02\n"))
    assert "column 5 (sigma_n_m): expected a sigma in [0.0001, 10000] or nan" in str(err)
    # finite but absurd: no ship, no sensor (seapath.fusion.plausible); these broke the maths downstream
    for row, words in (("10.25 90.0 -105 1600 0.01 0.01 0.02", "column 2 (lat_deg): expected a value in [-89.9"),
                       ("10.25 40 -105 1e300 0.01 0.01 0.02", "column 4 (h_m): expected a value in [-10000, 100000]"),
                       ("10.25 40 -105 1600 1e-300 0.01 0.02", "column 5 (sigma_n_m): expected a sigma in"),
                       ("10.25 40 -105 1600 0.01 1e300 0.02", "column 6 (sigma_e_m): expected a sigma in"),
                       ("1e300 40 -105 1600 0.01 0.01 0.02", "column 1 (t): expected a time within +-1e+10 s")):
        err = error_of(read_gnss_positions, write(tmp_path, good + row + "\n"))
        assert err.line == 2 and words in str(err), str(err)
    err = error_of(read_gnss_positions, write(tmp_path, good + "10.25 40 -105 nan 0.01 0.01 0.02\n"))
    assert "column 4 (h_m): expected a finite number" in str(err)
    err = error_of(read_gnss_positions, write(tmp_path, good + "10.25 40 -105 1600 0.01 0.01\n"))
    assert "expected 7 numeric columns (t lat_deg lon_deg h_m sigma_n_m sigma_e_m sigma_d_m), found 6" \
        in str(err)
    pos = read_gnss_positions(write(tmp_path, good + "10.25 40 -105 1600 nan nan nan\n"))
    assert math.isnan(pos.fixes()[1].sigma_n)                   # unknown sigma stays nan


def test_gnss_velocity_checks(tmp_path: Path) -> None:
    good = "10.0 1.0 2.0 -0.1 0.02 0.02 0.05\n"
    err = error_of(read_gnss_velocities, write(tmp_path, good + "9.0 1 2 3 0.02 0.02 0.05\n"))
    assert err.line == 2 and "expected time to increase" in str(err)
    err = error_of(read_gnss_velocities, write(tmp_path, good + "11.0 1 2 3 0.02 0 0.05\n"))
    assert "column 6 (sigma_ve)" in str(err)
    vel = read_gnss_velocities(write(tmp_path, good + "\n# gap\n20.0 1 2 3 0.02 0.02 0.05\n"))
    assert vel.velocities()[1].t == 20.0 and "f.txt:4: time jumps forward 10.000 s" in vel.warnings[0]
    for row, words in (("11.0 1e300 2 3 0.02 0.02 0.05", "expected a speed of at most 100 m/s, found 1e+300"),
                       ("11.0 1 2 3 1e-300 0.02 0.05", "column 5 (sigma_vn): expected a sigma in [0.0001, 100]")):
        err = error_of(read_gnss_velocities, write(tmp_path, good + row + "\n"))
        assert err.line == 2 and words in str(err), str(err)


# ---------------------------------------------------------------- NMEA logs

def test_nmea_log_pairs_and_counted_garbage(tmp_path: Path) -> None:
    lines = [
        "# recorded on the bridge",
        f"100.00 {encode_gga(1.7e9, 1.1, 0.18, 12.0, 40.0, 2, 10, 0.9)}",
        f"100.05\t{encode_hdt(2.0)}\r",
        "",
        "100.05 $GPGGA,garbage,\xff*00",
        "100.10",
        f"100.20 {encode_vtg(1.0, 5.0)}   ",
    ]
    path = write(tmp_path, "\n".join(lines) + "\n")
    pairs = list(iter_nmea_log(path))
    assert [t for t, _ in pairs] == [100.0, 100.05, 100.05, 100.10, 100.2]
    assert pairs[1][1] == encode_hdt(2.0) and pairs[3][1] == ""
    assert pairs[2][1].encode("latin-1") == b"$GPGGA,garbage,\xff*00"
    decoder = NmeaDecoder()
    results = list(decode_nmea_log(path, decoder))
    assert [isinstance(r, Decoded) for r in results] == [True, True, False, False, True]
    assert decoder.total == 5 and decoder.counts["accepted"] == 3 and decoder.counts["garbled"] == 2
    assert results[1].records[0].t == 100.05                    # t comes from the log, not the sentence


def test_nmea_log_bad_time_tag(tmp_path: Path) -> None:
    path = write(tmp_path, f"1.0 {encode_hdt(1.0)}\nx1.0 {encode_hdt(1.0)}\n")
    err = error_of(lambda p: list(iter_nmea_log(p)), path)
    assert err.line == 2 and "expected a finite time tag [s] then an NMEA sentence, found 'x1.0'" in str(err)
    path = write(tmp_path, f"1.0 {encode_hdt(1.0)}\nnan {encode_hdt(1.0)}\n", "n.txt")
    assert error_of(lambda p: list(iter_nmea_log(p)), path).line == 2
    path = write(tmp_path, f"2.0 {encode_hdt(1.0)}\n1.0 {encode_hdt(1.0)}\n", "b.txt")
    err = error_of(lambda p: list(iter_nmea_log(p)), path)
    assert err.line == 2 and "expected a time tag >= 2.0" in str(err)


def test_nmea_log_from_a_binary_stream() -> None:
    stream = io.BytesIO(b"5.0 UdPbC\x00\\s:IN0001,n:42*31\\$INHDT,123.45,T*14\r\n")
    (result,) = decode_nmea_log(stream)
    assert isinstance(result, Decoded) and result.tags["n"] == "42" and result.t == 5.0
