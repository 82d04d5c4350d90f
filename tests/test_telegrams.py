"""Telegram composition from a snapshot: worked state in every format, invalid forms, per-port options."""
from __future__ import annotations

import calendar
import math

import pytest

from seapath.io import em_attitude as em, tss1
from seapath.io.nmea import KNOT_MPS
from seapath.outputs.telegrams import TELEGRAMS, PortOptions, TelegramContext, compose, compose_telegrams
from seapath.service.processor import Snapshot

R = math.radians
NAN = math.nan
UTC = float(calendar.timegm((2024, 5, 14, 12, 34, 56)))


def worked_state(**kw) -> Snapshot:
    """TELEGRAMS.md §7: roll 2.50 port up, pitch 1.25 bow down, heave 0.32 m down, heading 123.45."""
    sog, cog = 10.50 * KNOT_MPS, R(120.10)
    s = Snapshot(t=100.0, lat=R(63 + 26.12340 / 60), lon=R(10 + 23.45670 / 60), h=12.34 + 39.87,
                 vel_n=(sog * math.cos(cog), sog * math.sin(cog), 0.0), roll=R(2.50), pitch=R(-1.25),
                 heading=R(123.45), heave=0.32, heave_rate=0.05, rate_b=(0.0, 0.0, R(12.3) / 60.0),
                 sigma_att=(R(0.02), R(0.02), R(0.05)), sigma_h=1.0, quality=2, status="NOMINAL",
                 heading_aided=True, heading_known=True, geoid_sep_m=39.87, nsat=12, hdop=0.8, utc=UTC)
    for k, v in kw.items():
        setattr(s, k, v)
    return s


def one(name: str, s: Snapshot, **opt) -> bytes:
    out = compose_telegrams((name,), s, PortOptions(**opt), TelegramContext((0.0, 0.0, 0.0), True))
    return out[0].data if out else b""


def test_worked_state_in_every_family() -> None:
    s = worked_state()
    assert one("GGA", s).startswith(b"$INGGA,123456.00,6326.12340,N,01023.45670,E,2,12,0.8,12.34,M,39.87,M,")
    assert one("RMC", s) == b"$INRMC,123456.00,A,6326.12340,N,01023.45670,E,10.50,120.10,140524,,,D,S*06\r\n"
    assert one("VTG", s) == b"$INVTG,120.10,T,,M,10.50,N,19.45,K,D*27\r\n"
    assert one("HDT", s) == b"$INHDT,123.45,T*14\r\n"
    assert one("THS", s) == b"$INTHS,123.45,A*16\r\n"
    assert one("ROT", s) == b"$INROT,12.3,A*11\r\n"
    assert one("ZDA", s) == b"$INZDA,123456.00,14,05,2024,00,00*75\r\n"
    assert one("GST", s).startswith(b"$INGST,123456.00,,0.71,0.71,,0.71,0.71,*")
    assert one("PSXN20", s) == b"$PSXN,20,0,0,0,0*3B\r\n"
    assert one("PSXN21", s) == b"$PSXN,21,1*27\r\n"
    assert one("PSXN23", s) == b"$PSXN,23,2.50,-1.25,123.45,0.32*14\r\n"
    assert one("PRDID", s) == b"$PRDID,-001.25,+002.50,123.45*7F\r\n"
    assert one("PHTRO", s) == b"$PHTRO,1.25,P,2.50,T*54\r\n"
    assert one("PHLIN", s) == b"$PHLIN,,,-0.320*7D\r\n"                  # surge/sway unknown: empty
    assert one("TSS1", s) == b":000000 -0032F 0250 -0125\r\n"
    assert one("EM3000", s) == bytes.fromhex("90 90 FA 00 83 FF E0 FF 39 30")  # no CR LF after binary
    assert one("EM1000", s) == bytes.fromhex("00 90 FA 00 83 FF E0 FF 39 30")


def test_pashr_worked_example_and_heave_sign_option() -> None:
    s = worked_state(quality=4)                                          # RTK fixed: aiding flag 2
    assert one("PASHR", s) == b"$PASHR,123456.000,123.45,T,+2.50,-1.25,-0.32,0.020,0.020,0.050,2,1*3B\r\n"
    assert b",+0.32," in one("PASHR", s, pashr_heave_positive="down")


def test_tss_roll_definition_matters_at_large_pitch() -> None:
    s = worked_state(roll=R(10.0), pitch=R(30.0))
    tss = math.degrees(tss1.tss_roll(R(10.0), R(30.0)))
    assert round(tss * 100) == 865                                       # asin(sin 10 cos 30) = 8.65 deg
    assert one("TSS1", s)[14:19] == b" 0865" and one("TSS1", s, roll_definition="euler")[14:19] == b" 1000"
    assert em.decode(one("EM3000", s)).roll == pytest.approx(R(8.65), abs=1e-4)
    assert em.decode(one("EM3000", s, roll_definition="euler")).roll == pytest.approx(R(10.0), abs=1e-4)


def test_invalid_forms_when_nothing_is_known() -> None:
    s = Snapshot(utc=UTC)                                                # LEVELLING, no fix, no heading
    assert one("GGA", s) == b"$INGGA,123456.00,,,,,0,00,,,M,,M,,*5F\r\n"
    assert one("RMC", s) == b"$INRMC,123456.00,V,,,,,,,140524,,,N,V*16\r\n"
    assert one("HDT", s) == b"$INHDT,,T*0B\r\n"
    assert one("THS", s) == b"$INTHS,,V*1E\r\n"
    assert one("ROT", s) == b"$INROT,,V*0B\r\n" or one("ROT", s).startswith(b"$INROT,,V*")
    assert one("PASHR", s) == b"$PASHR,,,,,,,,,,0,0*74\r\n"
    assert one("PSXN20", s) == b"$PSXN,20,2,2,2,2*3B\r\n"
    assert one("PSXN23", s) == b"$PSXN,23,,,,*38\r\n"
    assert one("TSS1", s) == b":000000  0000f 0000  0000\r\n"
    assert em.decode(one("EM3000", s)).status == em.STATUS_INVALID
    assert one("EM1000", s) == bytes.fromhex("00 90 FF 7F FF 7F FF 7F FF FF")
    assert one("PSXN22", s) == b""                                       # only while ALIGNING


def test_reduced_quality_while_aligning() -> None:
    s = worked_state(status="ALIGNING", heading_aided=False)
    assert one("PSXN20", s) == b"$PSXN,20,0,0,1,1*3B\r\n"
    assert em.decode(one("EM3000", s)).status == em.STATUS_REDUCED
    assert one("TSS1", s)[13:14] == b"f" and one("THS", s) == b"$INTHS,123.45,E*12\r\n"
    assert one("PSXN22", s).startswith(b"$PSXN,22,0.00,0.00*")


def test_omit_invalid_and_event_telegrams() -> None:
    s = Snapshot(utc=UTC)
    names = ("GGA", "HDT", "PSXN20", "PSXN21", "PSXN23", "EM3000")
    sent = compose_telegrams(names, s, PortOptions(invalid_data="omit"), TelegramContext(first=False))
    assert [t.name for t in sent] == ["PSXN20"]                         # the quality report always goes
    flagged = compose_telegrams(names, s, PortOptions(), TelegramContext(first=False))
    assert [t.name for t in flagged] == ["GGA", "HDT", "PSXN20", "PSXN23", "EM3000"]
    assert not any(t.valid for t in flagged if t.name != "PSXN20")


def test_every_telegram_composes_from_any_snapshot_and_the_foundation_api_stays() -> None:
    for s in (Snapshot(), worked_state(), worked_state(roll=NAN, heading=R(359.999), heave=150.0)):
        for name in TELEGRAMS:
            compose_telegrams((name,), s, PortOptions(), TelegramContext(first=True))
    assert compose(("HDT", "EM3000", "PSXN23"), worked_state()) == ["$INHDT,123.45,T*14",
                                                                     "$PSXN,23,2.50,-1.25,123.45,0.32*14"]
