"""NMEA input decoder: every sentence, framing (-450 header, TAG blocks, checksums), rejections."""
from __future__ import annotations

import math

import pytest

from seapath.fusion.types import CourseOverGround, GnssFix, Heading, SpeedLog, UtcTime
from seapath.io.nmea import KNOT_MPS, sentence
from seapath.io.nmea_frame import FramingPolicy
from seapath.io.nmea_in import (ROUTES, NmeaDecoder, NmeaGnssAssembler, NmeaInputPolicy,
                                TagSequenceMonitor)
from seapath.io.nmea_records import Decoded, GnssErrorStats, Reason, Rejection

R = math.radians
GGA = "$INGGA,123456.00,6326.12340,N,01023.45670,E,2,12,0.8,12.34,M,39.87,M,1.2,0123*6A"
VBW = "$VDVBW,10.20,-0.30,A,10.45,-0.40,A,,V,,V*55"
VHW = "$VWVHW,123.4,T,,M,10.20,N,18.89,K*75"


def ok(line: str | bytes, t: float = 1.5, policy: NmeaInputPolicy | None = None) -> Decoded:
    result = NmeaDecoder(policy).decode(line, t)
    assert isinstance(result, Decoded), result
    return result


def rejected(line: str | bytes, reason: Reason, policy: NmeaInputPolicy | None = None) -> Rejection:
    dec = NmeaDecoder(policy)
    result = dec.decode(line, 0.0)
    assert isinstance(result, Rejection), result
    assert result.reason is reason, result
    assert dec.counts == {reason.value: 1}
    assert result.raw == (line if isinstance(line, bytes) else line.encode("latin-1"))
    return result


# ---------------------------------------------------------------- sentences

def test_gga_fix() -> None:
    d = ok(GGA)
    (fix,) = d.records
    assert isinstance(fix, GnssFix) and d.address == "INGGA" and d.talker == "IN"
    assert fix.t == 1.5                                   # caller's time, not the sentence's
    assert fix.lat == pytest.approx(R(63 + 26.1234 / 60), abs=1e-13)
    assert fix.lon == pytest.approx(R(10 + 23.4567 / 60), abs=1e-13)
    assert fix.h == pytest.approx(52.21)                  # altitude + geoid separation = ellipsoidal
    assert (fix.quality, fix.nsat, fix.hdop) == (2, 12, 0.8)
    assert math.isnan(fix.sigma_n) and math.isnan(fix.sigma_d)


def test_gga_south_west_empty_fields_and_geoid_policy() -> None:
    line = sentence("GPGGA,000001,4012.5,S,10500.0,W,1,,,101.5,M,,M,,")
    fix = ok(line).records[0]
    assert fix.lat == pytest.approx(-R(40 + 12.5 / 60)) and fix.lon == pytest.approx(-R(105.0))
    assert (fix.nsat, math.isnan(fix.hdop), math.isnan(fix.h)) == (-1, True, True)
    fix = ok(line, policy=NmeaInputPolicy(geoid_sep_if_empty_m=0.0)).records[0]
    assert fix.h == 101.5


def test_gga_rejections() -> None:
    rejected("$INGGA,123456.00,,,,,0,00,,,M,,M,,*5F", Reason.INVALID_DATA)
    rejected(sentence("GPGGA,123456,6360.000,N,01023.4567,E,1,08,1.0,1.0,M,1.0,M,,"), Reason.BAD_FIELD)
    rejected(sentence("GPGGA,123456,6326.1234,X,01023.4567,E,1,08,1.0,1.0,M,1.0,M,,"), Reason.BAD_FIELD)
    rejected(sentence("GPGGA,123456,6326.1234,N,01023.4567,E,1,08,1.0,inf,M,1.0,M,,"), Reason.NON_FINITE)
    rejected(sentence("GPGGA,123456,6326.1234,N,01023.4567,E,1,08,1.0,1e3,M,1.0,M,,"), Reason.BAD_FIELD)
    rejected(sentence("GPGGA,256000,6326.1234,N,01023.4567,E,1,08,1.0,1.0,M,1.0,M,,"), Reason.BAD_FIELD)
    r = rejected(sentence("GPGGA,123456.00,6326.12340,N"), Reason.TOO_FEW_FIELDS)
    assert "at least 12" in r.message and "found 3" in r.message


def test_gga_longer_than_82_characters_is_accepted() -> None:
    line = sentence("GNGGA,123456.000,6326.123456789,N,01023.456789012,E,4,31,0.55,12.3456,M,39.8765,M,1.25,0123")
    assert len(line) + 2 > 82
    assert ok(line).records[0].quality == 4


@pytest.mark.parametrize("tail", ["", ",D", ",D,S"])
def test_rmc_11_12_13_fields(tail: str) -> None:
    line = sentence("GPRMC,123456.00,A,6326.12340,N,01023.45670,E,10.50,120.10,140524,,," [:-1] + tail)
    cog, utc = ok(line).records
    assert isinstance(cog, CourseOverGround) and isinstance(utc, UtcTime)
    assert cog.speed == pytest.approx(10.5 * KNOT_MPS) and cog.course == pytest.approx(R(120.1))
    assert utc.utc == 1715690096.0 and utc.t == 1.5


def test_rmc_invalid_and_without_date() -> None:
    rejected("$INRMC,123456.00,V,,,,,,,140524,,,N,V*16", Reason.INVALID_DATA)
    rejected(sentence("GPRMC,123456.00,A,6326.1,N,01023.4,E,1.0,10.0,140524,,,N"), Reason.INVALID_DATA)
    rejected(sentence("GPRMC,123456.00,A,6326.1,N,01023.4,E,1.0,10.0,310224,,,A"), Reason.BAD_FIELD)
    (cog,) = ok(sentence("GPRMC,123456.00,A,6326.1,N,01023.4,E,0.0,,,,,A")).records
    assert cog.speed == 0.0 and math.isnan(cog.course)   # course unknown at rest


def test_vtg_new_and_old_forms() -> None:
    (new,) = ok("$INVTG,120.10,T,,M,10.50,N,19.45,K,D*27").records
    (old,) = ok(sentence("GPVTG,120.10,,10.50,19.45")).records
    (kmh,) = ok(sentence("GPVTG,120.10,T,,M,,N,19.45,K,A")).records
    assert new.speed == pytest.approx(10.5 * KNOT_MPS) and old == new
    assert kmh.speed == pytest.approx(19.45 / 3.6)
    rejected(sentence("GPVTG,,T,,M,,N,,K,N"), Reason.INVALID_DATA)
    rejected(sentence("GPVTG,120.10,T,,M,10.50,N,19.45,K,E"), Reason.INVALID_DATA)   # dead reckoning
    rejected(sentence("GPVTG,120.10,T,,X,10.50,N,19.45,K,A"), Reason.BAD_FIELD)
    rejected(sentence("GPVTG,120.10,T,,M,10.50"), Reason.TOO_FEW_FIELDS)


def test_gst_zda_hdt_ths_rot() -> None:
    (gst,) = ok("$INGST,123456.00,0.80,0.60,0.40,35.0,0.50,0.45,0.90*71").records
    assert isinstance(gst, GnssErrorStats) and gst.utc_tod == 45296.0 and gst.orient == pytest.approx(R(35))
    (zda,) = ok("$INZDA,123456.00,14,05,2024,00,00*75").records
    assert zda == UtcTime(1.5, 1715690096.0)
    (hdt,) = ok("$HEHDT,123.450,T*2E").records
    assert isinstance(hdt, Heading) and hdt.heading == pytest.approx(R(123.45)) and hdt.source == "HEHDT"
    (ths,) = ok("$INTHS,123.45,A*16").records
    assert ths.heading == pytest.approx(R(123.45))
    assert ok(sentence("HETHS,316.70,E")).records[0].heading == pytest.approx(R(316.7))
    assert ok(sentence("INHDT,360.00,T")).records[0].heading == 0.0
    (rot,) = ok("$INROT,12.3,A*11").records
    assert rot.rate == pytest.approx(R(12.3) / 60)          # + bow to starboard
    assert ok(sentence("TIROT,-3.0,A")).records[0].rate < 0


def test_heading_and_rot_invalid_forms() -> None:
    rejected("$INHDT,,T*0B", Reason.INVALID_DATA)
    r = rejected("$INTHS,,V*1E", Reason.INVALID_DATA)          # invalid data, not a parse error
    assert "mode 'V'" in r.message
    rejected(sentence("INTHS,123.45,V"), Reason.INVALID_DATA)
    rejected(sentence("INTHS,123.45,X"), Reason.BAD_FIELD)
    rejected(sentence("INHDT,361.0,T"), Reason.BAD_FIELD)
    rejected(sentence("INHDT,NaN,T"), Reason.NON_FINITE)
    rejected(sentence("INROT,12.3,V"), Reason.INVALID_DATA)


def test_vbw_reference_input() -> None:
    water, ground = ok(VBW).records
    assert water == SpeedLog(1.5, pytest.approx(10.20 * KNOT_MPS), pytest.approx(-0.30 * KNOT_MPS), False)
    assert ground == SpeedLog(1.5, pytest.approx(10.45 * KNOT_MPS), pytest.approx(-0.40 * KNOT_MPS), True)
    assert water.transverse < 0                              # "-" = port, + = starboard
    (only_water,) = ok(sentence("IIVBW,5.0,,A,,,V")).records
    assert only_water.longitudinal == pytest.approx(5 * KNOT_MPS) and math.isnan(only_water.transverse)
    rejected(sentence("VDVBW,5.0,0.1,V,5.1,0.1,V"), Reason.INVALID_DATA)


def test_vhw_reference_input() -> None:
    (log,) = ok(VHW).records
    assert log.longitudinal == pytest.approx(10.20 * KNOT_MPS)
    assert math.isnan(log.transverse) and not log.ground
    assert ok(sentence("VWVHW,,T,,M,,N,18.89,K")).records[0].longitudinal == pytest.approx(18.89 / 3.6)
    rejected(sentence("VWVHW,123.4,T,,M,,N,,K"), Reason.INVALID_DATA)


def test_psxn() -> None:
    (q,) = ok(sentence("PSXN,20,0,1,2,0")).records
    assert (q.horizontal, q.height, q.heading, q.roll_pitch) == (0, 1, 2, 0)
    (att,) = ok("$PSXN,23,1.28,1.93,104.68,-0.24*18").records        # Seapath 320+ log sample
    assert att.roll == pytest.approx(R(1.28)) and att.heave == -0.24
    rejected(sentence("PSXN,20,0,0,3,0"), Reason.BAD_FIELD)
    rejected(sentence("PSXN,21,1"), Reason.IGNORED)
    rejected(sentence("PSXN,99,1"), Reason.UNKNOWN_SENTENCE)


def test_psxn_is_read_by_the_rule_it_is_written_by() -> None:
    """The input decoder and the encoder share io.psxn's field table: what we write reads back
    exactly, and the table's limits (pitch within +-90 deg) hold on input too."""
    from seapath.io import psxn
    att = psxn.Psxn23(R(-2.5), R(1.25), R(359.99), -0.32)
    (rec,) = ok(psxn.PSXN23.encode(att)).records
    assert (rec.roll, rec.pitch, rec.heading, rec.heave) == (att.roll, att.pitch, att.heading, att.heave_down)
    (rates,) = ok(psxn.encode_psxn24(R(0.5), R(-0.2), R(0.21), 0.05)).records
    assert rates.roll_rate == pytest.approx(R(0.5), abs=1e-15) and rates.heave_rate == 0.05
    rejected(sentence("PSXN,23,1.00,95.00,10.00,0.10"), Reason.BAD_FIELD)
    rejected(sentence("PSXN,23,,,,"), Reason.INVALID_DATA)


# ---------------------------------------------------------------- framing

def test_iec450_header_and_tag_blocks() -> None:
    d = ok(b"UdPbC\x00\\s:IN0001,n:42*31\\$INHDT,123.45,T*14\r\n")
    assert dict(d.tags) == {"s": "IN0001", "n": "42"}
    d = ok(b"UdPbC\x00\\s:IN0001,n:43,c:1715690096*47\\$INTHS,123.45,A*16\r\n")
    assert d.tags["c"] == "1715690096" and d.raw.startswith(b"UdPbC\x00")
    assert ok("\\s:IN0001,n:42*31\\$INHDT,123.45,T*14").tags["s"] == "IN0001"   # TAG without header
    r = rejected(b"UdPbC\x00\\s:IN0001,n:42*32\\$INHDT,123.45,T*14", Reason.BAD_CHECKSUM)
    assert "TAG block" in r.message
    rejected(b"\\s:IN0001,n:42*31$INHDT,123.45,T*14", Reason.GARBLED)          # unterminated
    r = rejected(b"\\s:IN0001,n:42*31\\$INHDT,123.45,T*15", Reason.BAD_CHECKSUM)
    assert dict(r.tags) == {"s": "IN0001", "n": "42"}      # tags kept for loss counting
    rejected(b"RrUdP\x00binary", Reason.GARBLED)


def _one_digit_checksum_line() -> tuple[str, str]:
    for k in range(1000):
        for body in (f"INHDT,{k},T", f"INHDT,{k / 10:.1f},T"):
            if sentence(body)[-2] == "0":
                return body, f"${body}*{sentence(body)[-1]}"
    raise AssertionError


def test_checksum_policy() -> None:
    rejected("$INHDT,123.45,T", Reason.BAD_CHECKSUM)
    rejected("$INHDT,123.45,T*15", Reason.BAD_CHECKSUM)
    rejected("$INHDT,123.45,T*1", Reason.BAD_CHECKSUM)
    rejected("$INHDT,123.45,T*14*14", Reason.BAD_CHECKSUM)
    assert ok("$INHDT,123.45,T*14\r\n").records
    assert ok("$HEHDT,123.450,T*2e").records                 # lower-case hex accepted
    lenient = NmeaInputPolicy(framing=FramingPolicy(require_checksum=False))
    assert ok("$INHDT,123.45,T", policy=lenient).records
    body, short = _one_digit_checksum_line()
    rejected(short, Reason.BAD_CHECKSUM)
    one_digit = NmeaInputPolicy(framing=FramingPolicy(accept_one_digit_checksum=True))
    assert ok(short, policy=one_digit).records
    assert not isinstance(NmeaDecoder(one_digit).decode(short[:-1] + "F", 0.0), Decoded)


def test_garbled_unknown_ignored_and_limits() -> None:
    rejected("hello world", Reason.GARBLED)
    rejected("", Reason.GARBLED)
    rejected(b"$INHDT,1\xff3.45,T*14", Reason.GARBLED)
    rejected(b"xx$INHDT,123.45,T*14", Reason.GARBLED)        # junk before '$' is not skipped
    rejected(sentence("IN,1"), Reason.GARBLED)
    rejected(sentence("GPXYZ,1,2"), Reason.UNKNOWN_SENTENCE)
    rejected(sentence("GPGSV,1,1,00"), Reason.IGNORED)
    rejected("$" + "A" * 2000, Reason.GARBLED)
    assert all(r.min_fields >= 0 for r in ROUTES.values())


def test_every_truncation_of_a_valid_line_is_rejected() -> None:
    for line in (GGA, VBW, VHW, "$INTHS,123.45,A*16"):
        dec = NmeaDecoder()
        for n in range(len(line)):
            assert isinstance(dec.decode(line[:n], 0.0), Rejection), line[:n]
        assert dec.counts["accepted"] == 0 and dec.total == len(line)


# ---------------------------------------------------------------- stateful helpers

def test_assembler_merges_fresh_gst_into_following_fixes() -> None:
    dec, asm = NmeaDecoder(), NmeaGnssAssembler(max_age_s=1.5)
    gst = "$INGST,123456.00,0.80,0.60,0.40,35.0,0.50,0.45,0.90*71"
    assert asm.feed(dec.decode(GGA, 9.0)) == (dec.decode(GGA, 9.0).records[0],)   # no GST yet: nan sigmas
    assert asm.feed(dec.decode(gst, 10.0)) == ()
    (fix,) = asm.feed(dec.decode(GGA, 11.0))
    assert (fix.sigma_n, fix.sigma_e, fix.sigma_d) == (0.5, 0.45, 0.9)
    (stale,) = asm.feed(dec.decode(GGA, 12.0))
    assert math.isnan(stale.sigma_n)
    (other,) = asm.feed(dec.decode(sentence(GGA[1:-3].replace("INGGA", "GPGGA")), 10.5))
    assert math.isnan(other.sigma_n)                          # another talker: not merged
    assert asm.feed(dec.decode("garbage", 13.0)) == ()
    hdt = asm.feed(dec.decode("$INHDT,123.45,T*14", 13.0))
    assert isinstance(hdt[0], Heading)


def test_tag_sequence_monitor() -> None:
    mon = TagSequenceMonitor()
    seq = [("A", "1"), ("A", "2"), ("A", "5"), ("B", "7"), ("A", "5"), ("A", "1"), ("A", "x")]
    lost = [mon.update({"s": s, "n": n}) for s, n in seq]
    assert lost == [0, 0, 2, 0, 0, 0, 0]
    assert (mon.lost["A"], mon.duplicates["A"], mon.resets["A"]) == (2, 1, 1)


def test_counts_cover_every_line_once() -> None:
    dec = NmeaDecoder()
    lines = [GGA, VBW, VHW, "junk", "$INHDT,,T*0B", sentence("GPGSV,1"), "$INHDT,123.45,T*00"]
    for line in lines:
        dec.decode(line, 0.0)
    assert dec.total == len(lines)
    assert dec.counts == {"accepted": 3, "garbled": 1, "invalid_data": 1, "ignored": 1, "bad_checksum": 1}
