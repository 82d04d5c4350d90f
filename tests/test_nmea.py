"""NMEA output encoders: golden vectors of TELEGRAMS.md §2/§4/§7, byte-exact, and round trips."""
from __future__ import annotations

import calendar
import math
import random

import pynmea2
import pytest

from seapath.io import nmea, psxn
from seapath.io.nmea import KNOT_MPS, NmeaDecimals, checksum, sentence
from seapath.io.nmea_in import NmeaDecoder
from seapath.io.nmea_records import Decoded

NAN = math.nan
R = math.radians

# Worked state of TELEGRAMS.md §2 and §7.
UTC = float(calendar.timegm((2024, 5, 14, 12, 34, 56)))
LAT = R(63 + 26.12340 / 60)
LON = R(10 + 23.45670 / 60)
HEADING = R(123.45)
ROLL = R(2.50)            # port up = + starboard down (our roll)
PITCH = R(-1.25)          # 1.25 deg bow down
HEAVE_DOWN = 0.32         # 0.32 m below mean, + down
COG = R(120.10)
SOG = 10.50 * KNOT_MPS
ROT = R(12.3) / 60.0      # + 12.3 deg/min, bow to starboard

GOLDEN = {
    "gga": (lambda: nmea.encode_gga(UTC, LAT, LON, 12.34, 39.87, 2, 12, 0.8, 1.2, 123),
            "$INGGA,123456.00,6326.12340,N,01023.45670,E,2,12,0.8,12.34,M,39.87,M,1.2,0123*6A"),
    "rmc": (lambda: nmea.encode_rmc(UTC, LAT, LON, SOG, COG, True),
            "$INRMC,123456.00,A,6326.12340,N,01023.45670,E,10.50,120.10,140524,,,D,S*06"),
    "vtg": (lambda: nmea.encode_vtg(COG, SOG), "$INVTG,120.10,T,,M,10.50,N,19.45,K,D*27"),
    "hdt": (lambda: nmea.encode_hdt(HEADING), "$INHDT,123.45,T*14"),
    "ths": (lambda: nmea.encode_ths(HEADING), "$INTHS,123.45,A*16"),
    "rot": (lambda: nmea.encode_rot(ROT), "$INROT,12.3,A*11"),
    "zda": (lambda: nmea.encode_zda(UTC), "$INZDA,123456.00,14,05,2024,00,00*75"),
    "gst": (lambda: nmea.encode_gst(UTC, 0.80, 0.60, 0.40, R(35.0), 0.50, 0.45, 0.90),
            "$INGST,123456.00,0.80,0.60,0.40,35.0,0.50,0.45,0.90*71"),
    "psxn20": (lambda: psxn.encode_psxn20(0, 0, 0, 0), "$PSXN,20,0,0,0,0*3B"),
    "psxn23": (lambda: psxn.encode_psxn23(ROLL, PITCH, HEADING, HEAVE_DOWN),
               "$PSXN,23,2.50,-1.25,123.45,0.32*14"),
    "psxn24": (lambda: psxn.encode_psxn24(R(0.50), R(-0.20), R(0.21), 0.05),
               "$PSXN,24,0.50,-0.20,0.21,0.05*13"),
    "vbw": (lambda: nmea.encode_vbw(10.20 * KNOT_MPS, -0.30 * KNOT_MPS, True,
                                    10.45 * KNOT_MPS, -0.40 * KNOT_MPS, True),
            "$VDVBW,10.20,-0.30,A,10.45,-0.40,A,,V,,V*55"),
    "vhw": (lambda: nmea.encode_vhw(R(123.4), 10.20 * KNOT_MPS), "$VWVHW,123.4,T,,M,10.20,N,18.89,K*75"),
    # invalid-data forms
    "gga_invalid": (lambda: nmea.encode_gga(UTC, NAN, NAN, NAN, NAN, 0, 0, NAN),
                    "$INGGA,123456.00,,,,,0,00,,,M,,M,,*5F"),
    "rmc_invalid": (lambda: nmea.encode_rmc(UTC, NAN, NAN, NAN, NAN, False),
                    "$INRMC,123456.00,V,,,,,,,140524,,,N,V*16"),
    "hdt_invalid": (lambda: nmea.encode_hdt(NAN), "$INHDT,,T*0B"),
    "ths_invalid": (lambda: nmea.encode_ths(NAN), "$INTHS,,V*1E"),
}


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_byte_exact(name: str) -> None:
    encode, expected = GOLDEN[name]
    assert encode() == expected


def test_gga_is_exactly_82_chars_with_crlf() -> None:
    assert len(GOLDEN["gga"][0]() + "\r\n") == 82


@pytest.mark.parametrize("name", sorted(n for n in GOLDEN if not n.startswith("ths")))
def test_golden_parses_with_pynmea2(name: str) -> None:
    """pynmea2 1.19 cannot parse THS at all (reference §3.3); every other golden line parses strictly."""
    msg = pynmea2.parse(GOLDEN[name][1], check=True)
    assert msg.data


def test_pynmea2_reads_worked_values() -> None:
    gga = pynmea2.parse(GOLDEN["gga"][1], check=True)
    assert gga.latitude == pytest.approx(63 + 26.1234 / 60, abs=1e-9)
    assert gga.longitude == pytest.approx(10 + 23.4567 / 60, abs=1e-9)
    assert (gga.gps_qual, gga.num_sats, gga.altitude) == (2, "12", 12.34)
    rmc = pynmea2.parse(GOLDEN["rmc"][1], check=True)
    assert (rmc.spd_over_grnd, rmc.true_course, rmc.nav_status) == (10.5, 120.1, "S")
    sxn = pynmea2.parse(GOLDEN["psxn23"][1], check=True)
    assert (sxn.roll, sxn.pitch, sxn.head, sxn.heave) == (2.5, -1.25, 123.45, 0.32)


def _decode(line: str) -> Decoded:
    result = NmeaDecoder().decode(line, 7.0)
    assert isinstance(result, Decoded), result
    return result


def test_golden_decodes_with_our_parser() -> None:
    fix = _decode(GOLDEN["gga"][1]).records[0]
    assert (fix.lat, fix.lon) == (pytest.approx(LAT, abs=1e-12), pytest.approx(LON, abs=1e-12))
    assert fix.h == pytest.approx(12.34 + 39.87) and fix.t == 7.0
    cog, utc = _decode(GOLDEN["rmc"][1]).records
    assert (cog.course, cog.speed, utc.utc) == (pytest.approx(COG), pytest.approx(SOG), UTC)
    assert _decode(GOLDEN["zda"][1]).records[0].utc == UTC
    assert _decode(GOLDEN["ths"][1]).records[0].heading == pytest.approx(HEADING)
    assert _decode(GOLDEN["rot"][1]).records[0].rate == pytest.approx(ROT)
    att = _decode(GOLDEN["psxn23"][1]).records[0]
    assert (att.roll, att.pitch, att.heave) == (pytest.approx(ROLL), pytest.approx(PITCH), HEAVE_DOWN)
    gst = _decode(GOLDEN["gst"][1]).records[0]
    assert (gst.sigma_lat, gst.sigma_lon, gst.sigma_alt) == (0.5, 0.45, 0.9)


def test_checksum_and_framing() -> None:
    assert checksum("INHDT,123.45,T") == 0x14
    assert sentence("INHDT,,T") == "$INHDT,,T*0B"
    for bad in ("IN*HDT", "IN$HDT", "INHDT\r\n", "INHDT,\u00e9"):
        with pytest.raises(ValueError):
            sentence(bad)


def test_rounding_carries() -> None:
    """Rounding happens once at the printed resolution, then carries into degrees, hours, date."""
    lat = R(10 + 59.999996 / 60)
    assert nmea.encode_gga(UTC, lat, -lat, 0.0, 0.0, 1, 5, 1.0).split(",")[2:6] == \
        ["1100.00000", "N", "01100.00000", "W"]
    midnight = float(calendar.timegm((2024, 5, 14, 23, 59, 59))) + 0.996
    fields = nmea.encode_rmc(midnight, LAT, LON, SOG, COG, True).split(",")
    assert (fields[1], fields[9]) == ("000000.00", "150524")
    assert nmea.encode_hdt(R(359.996)) == sentence("INHDT,0.00,T")
    assert psxn.encode_psxn23(R(-0.001), 0.0, 0.0, -0.001) == sentence("PSXN,23,0.00,0.00,0.00,0.00")


def test_decimals_are_parameters() -> None:
    d = NmeaDecimals(minutes=7, time=3)
    line = nmea.encode_gga(UTC, LAT, LON, 12.34, 39.87, 4, 20, 0.6, decimals=d)
    assert line.startswith("$INGGA,123456.000,6326.1234000,N,01023.4567000,E,4,20,0.6,")


def test_signs_and_invalid_forms() -> None:
    assert nmea.encode_rot(-ROT) == sentence("INROT,-12.3,A")       # bow to port
    assert nmea.encode_rot(ROT, valid=False) == sentence("INROT,,V")
    assert nmea.encode_vtg(NAN, NAN) == sentence("INVTG,,T,,M,,N,,K,N")
    assert nmea.encode_vtg(NAN, 0.0) == sentence("INVTG,,T,,M,0.00,N,0.00,K,D")   # COG unknown at rest
    assert nmea.encode_vbw(NAN, NAN, False) == sentence("VDVBW,,,V,,,V,,V,,V")
    assert nmea.encode_rmc(UTC, LAT, LON, SOG, COG, True, nav_status=None).count(",") == 12   # 2.3 form
    assert nmea.encode_gga(UTC, LAT, LON, 1.0, 2.0, 0, 7, 1.1).split(",")[2:7] == ["", "", "", "", "0"]
    assert psxn.encode_psxn23(NAN, NAN, NAN, NAN) == sentence("PSXN,23,,,,")
    with pytest.raises(ValueError):
        psxn.encode_psxn20(0, 3, 0, 0)
    with pytest.raises(ValueError):
        nmea.encode_hdt(HEADING, talker="I*")


def test_random_round_trip_through_our_decoder() -> None:
    """Encode random states, decode them back within the printed resolution."""
    rng = random.Random(1234)
    dec = NmeaDecoder()
    for _ in range(300):
        lat, lon = R(rng.uniform(-89.9, 89.9)), R(rng.uniform(-179.9, 179.9))
        utc = rng.uniform(3.2e8, 3.4e9)      # RMC's two-digit year: 1980..2079
        alt, sep, sog, cog = rng.uniform(-50, 500), rng.uniform(-100, 100), rng.uniform(0, 30), R(rng.uniform(0, 359.9))
        fix = dec.decode(nmea.encode_gga(utc, lat, lon, alt, sep, 1, 9, 1.0), 0.0).records[0]
        assert abs(fix.lat - lat) <= R(0.5e-5 / 60) + 1e-15 and abs(fix.lon - lon) <= R(0.5e-5 / 60) + 1e-15
        assert abs(fix.h - (alt + sep)) <= 0.0100001
        cog_rec, utc_rec = dec.decode(nmea.encode_rmc(utc, lat, lon, sog, cog, True), 0.0).records
        assert abs(utc_rec.utc - utc) <= 0.005 + 1e-6
        assert abs(cog_rec.speed - sog) <= 0.005 * KNOT_MPS + 1e-12
        assert abs(math.remainder(cog_rec.course - cog, 2 * math.pi)) <= R(0.005) + 1e-12
    assert dec.counts["accepted"] == 600
