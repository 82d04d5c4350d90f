"""Golden vectors of TELEGRAMS.md §4, §5, §7 for every output codec: byte-exact, decoded back, invalid forms."""
from __future__ import annotations

import calendar
import math

import pynmea2
import pytest

from seapath.io import ashtech, em_attitude as em, iec450, ixblue, psxn, rdi, tss1
from seapath.io.codec import CountingDecoder
from seapath.io.nmea_frame import Reject
from seapath.io.nmea_records import Reason, Rejection

R = math.radians
NAN = math.nan
UTC = float(calendar.timegm((2024, 5, 14, 12, 34, 56)))
ROLL, PITCH, HEADING, HEAVE_DOWN = R(2.50), R(-1.25), R(123.45), 0.32    # the worked state of §7

# (table or module, message, exact wire text)
TEXT_GOLDEN = [
    (psxn.PSXN20, psxn.Psxn20(0, 0, 0, 0), "$PSXN,20,0,0,0,0*3B"),
    (psxn.PSXN21, psxn.Psxn21(1), "$PSXN,21,1*27"),
    (psxn.PSXN23, psxn.Psxn23(ROLL, PITCH, HEADING, HEAVE_DOWN), "$PSXN,23,2.50,-1.25,123.45,0.32*14"),
    (psxn.PSXN24, psxn.Psxn24(R(0.50), R(-0.20), R(0.21), 0.05), "$PSXN,24,0.50,-0.20,0.21,0.05*13"),
    (ashtech.PASHR, ashtech.Pashr(UTC, HEADING, ROLL, PITCH, -HEAVE_DOWN, R(0.02), R(0.02), R(0.05), 2, 1),
     "$PASHR,123456.000,123.45,T,+2.50,-1.25,-0.32,0.020,0.020,0.050,2,1*3B"),
    (ashtech.PASHR, ashtech.INVALID, "$PASHR,,,,,,,,,,0,0*74"),
    (rdi.PRDID, rdi.Prdid(PITCH, ROLL, HEADING), "$PRDID,-001.25,+002.50,123.45*7F"),
    (ixblue.PHTRO, ixblue.Phtro(PITCH, ROLL), "$PHTRO,1.25,P,2.50,T*54"),
    (ixblue.PHLIN, ixblue.Phlin(0.0, 0.0, HEAVE_DOWN), "$PHLIN,0.000,0.000,-0.320*7D"),
]


@pytest.mark.parametrize("table, msg, wire", TEXT_GOLDEN, ids=[w[:9] + w[-3:] for _, _, w in TEXT_GOLDEN])
def test_text_golden_encodes_byte_exact_and_decodes_back(table, msg, wire) -> None:
    assert table.encode(msg) == wire
    back = table.decode(wire.encode() + b"\r\n")
    assert table.encode(back) == wire                           # decode -> encode is byte-exact
    for name, value in vars(msg).items():
        got = getattr(back, name)
        if name == "utc":
            assert math.isnan(value) and math.isnan(got) or got == pytest.approx(value % 86400.0)
        elif isinstance(value, float) and math.isnan(value):
            assert got is None or math.isnan(got)
        elif isinstance(value, float):
            assert got == pytest.approx(value, abs=1e-4)
        else:
            assert got == value
    pynmea2.parse(wire, check=True)                              # a third-party parser agrees on framing


def test_sign_conventions_of_the_worked_state() -> None:
    """§4.10: roll 2.50 port up, pitch 1.25 bow down, heave 0.32 m down in every family."""
    assert psxn.PSXN23.encode(psxn.Psxn23(ROLL, PITCH, HEADING, HEAVE_DOWN)).split(",")[2:6:3] == ["2.50", "0.32*14"]
    line = tss1.encode(tss1.Tss1(0.0, 0.0, HEAVE_DOWN, "F", tss1.tss_roll(ROLL, PITCH), PITCH))
    assert (line[8:13], line[14:19], line[20:25]) == ("-0032", " 0250", "-0125")   # heave + up in TSS1
    assert ixblue.PHTRO.encode(ixblue.Phtro(PITCH, ROLL)).startswith("$PHTRO,1.25,P,2.50,T")
    d = em.encode(em.EmAttitude(em.STATUS_VALID, ROLL, PITCH, HEAVE_DOWN, HEADING))
    assert int.from_bytes(d[6:8], "little", signed=True) == -32                     # EM heave + up


def test_pynmea2_reads_our_pashr_and_psxn_fields() -> None:
    m = pynmea2.parse("$PASHR,123456.000,123.45,T,+2.50,-1.25,-0.32,0.020,0.020,0.050,2,1*3B", check=True)
    assert (float(m.true_heading), float(m.roll), float(m.pitch), float(m.heave)) == (123.45, 2.5, -1.25, -0.32)
    m = pynmea2.parse("$PSXN,23,2.50,-1.25,123.45,0.32*14", check=True)
    assert (m.roll, m.pitch, m.head, m.heave) == (2.50, -1.25, 123.45, 0.32)   # pynmea2: roll + port up, heave + down


def test_tss1_golden_and_novatel_example() -> None:
    msg = tss1.Tss1(0.0, 0.0, HEAVE_DOWN, "F", tss1.tss_roll(ROLL, PITCH), PITCH)
    assert math.degrees(msg.roll_tss) == pytest.approx(2.4994, abs=1e-4)            # §4.2: rounds to 0250
    assert tss1.encode(msg) == ":000000 -0032F 0250 -0125"
    assert tss1.encode(tss1.decode(b":000000 -0032F 0250 -0125\r\n")) == ":000000 -0032F 0250 -0125"
    n = tss1.decode(":00FFCA -0003F-0325  0319")
    assert n.h_accel == 0 and n.v_accel_up * 100 == pytest.approx(-3.375)          # -3.4 cm/s^2
    assert n.heave_down == pytest.approx(0.03) and n.status == "F"
    assert math.degrees(n.roll_tss) == pytest.approx(-3.25) and math.degrees(n.pitch) == pytest.approx(3.19)
    assert tss1.encode(n) == ":00FFCA -0003F-0325  0319"


def test_tss1_invalid_form_is_lower_case_with_zeros() -> None:
    line = tss1.encode(tss1.Tss1(0.0, 0.0, NAN, "F", NAN, NAN))
    assert line == ":000000  0000f 0000  0000" and len(line) == 25
    assert tss1.encode(tss1.Tss1(0.0, 0.0, 123.0, "F", 0.0, 0.0))[13] == "f"      # heave beyond 99.99 m


def test_em3000_and_em1000_golden() -> None:
    msg = em.EmAttitude(em.STATUS_VALID, ROLL, PITCH, HEAVE_DOWN, HEADING)
    assert em.encode(msg) == bytes.fromhex("90 90 FA 00 83 FF E0 FF 39 30")
    back = em.decode(bytes.fromhex("90 90 FA 00 83 FF E0 FF 39 30"))
    assert back.status == 0x90 and math.degrees(back.heading) == pytest.approx(123.45)
    assert back.heave_down == pytest.approx(0.32) and math.degrees(back.roll) == pytest.approx(2.50)
    em1000 = em.EmAttitude(em.EM1000_STATUS, ROLL, PITCH, HEAVE_DOWN, HEADING)
    assert em.encode(em1000) == bytes.fromhex("00 90 FA 00 83 FF E0 FF 39 30")
    assert em.is_em1000(em.decode(em.encode(em1000)))


def test_em_heading_is_unsigned_above_327_deg() -> None:
    d = em.encode(em.EmAttitude(0x90, 0.0, 0.0, 0.0, R(350.00)))
    assert d[8:10] == (35000).to_bytes(2, "little")
    assert math.degrees(em.decode(d).heading) == pytest.approx(350.0)


def test_em_invalid_forms() -> None:
    d = em.encode(em.EmAttitude(em.STATUS_INVALID, NAN, NAN, NAN, NAN))
    assert d == bytes.fromhex("A0 90 FF 7F FF 7F FF 7F FF FF")
    back = em.decode(d)
    assert back.status == 0xA0 and all(math.isnan(x) for x in (back.roll, back.pitch, back.heave_down, back.heading))
    assert math.isnan(em.decode(em.encode(em.EmAttitude(0, 0.0, 0.0, 12.0, 0.0))).heave_down)   # > 9.99 m


def test_iec450_golden_datagrams() -> None:
    assert iec450.datagram("$INHDT,123.45,T*14", "IN0001", 42) == b"UdPbC\x00\\s:IN0001,n:42*31\\$INHDT,123.45,T*14\r\n"
    d = iec450.datagram("$INTHS,123.45,A*16", "IN0001", 43, 1715690096.7)
    assert d == b"UdPbC\x00\\s:IN0001,n:43,c:1715690096*47\\$INTHS,123.45,A*16\r\n"
    assert iec450.parse(d) == ({"s": "IN0001", "n": "43", "c": "1715690096"}, "$INTHS,123.45,A*16")


def test_iec450_transmission_groups_and_line_count() -> None:
    assert iec450.group_of("$INGGA,...") == iec450.GROUPS["NAVD"] == iec450.Group("NAVD", "239.192.0.4", 60004)
    assert iec450.group_of("$PSXN,23,...").name == iec450.group_of("$PASHR,...").name == "PROP"
    assert iec450.GROUPS["PROP"].address == "239.192.0.8" and iec450.group_of("$HEHDT,1,T").name == "SATD"
    assert iec450.group_of("$ZAZDA,").name == "TIME"
    c = iec450.LineCounter()
    assert [c.next("NAVD") for _ in range(3)] == [1, 2, 3] and c.next("PROP") == 1
    for _ in range(996):
        c.next("NAVD")
    assert c.next("NAVD") == 1                                   # 999 wraps to 1, never 0


@pytest.mark.parametrize("table, line, reason", [
    (psxn.PSXN23, b"$PSXN,23,2.50,-1.25,123.45,0.32*15", Reason.BAD_CHECKSUM),
    (psxn.PSXN23, b"$PSXN,24,0.50,-0.20,0.21,0.05*13", Reason.UNKNOWN_SENTENCE),
    (psxn.PSXN23, b"$PSXN,23,2.50,-1.25*14", Reason.TOO_FEW_FIELDS),
    (ashtech.PASHR, b"$PASHR,POS,0,1*00", Reason.BAD_CHECKSUM),
    (rdi.PRDID, b"$PRDID,x,1,2*1C", Reason.BAD_FIELD),
])
def test_counting_decoder_rejects_and_counts(table, line, reason) -> None:
    dec = CountingDecoder(table.decode, "t")
    r = dec.decode(line)
    assert isinstance(r, Rejection) and r.reason == reason and r.raw == line
    assert dec.counts[reason.value] == 1 and dec.total == 1


def test_tss1_and_em_reject_garbage() -> None:
    for bad in (b"", b":000000 -0032X 0250 -0125", b":00000G -0032F 0250 -0125", b":000000 -00A2F 0250 -0125"):
        with pytest.raises(Reject):
            tss1.decode(bad)
    for bad in (b"\x90" * 9, bytes.fromhex("90 91 FA 00 83 FF E0 FF 39 30"), bytes.fromhex("55 90 00 00 00 00 00 00 00 00")):
        with pytest.raises(Reject):
            em.decode(bad)


def _text_tables() -> list:
    from seapath.io.codec import SentenceTable
    mods = (ashtech, ixblue, psxn, rdi)
    return [t for m in mods for t in vars(m).values() if isinstance(t, SentenceTable)]


@pytest.mark.parametrize("table", _text_tables(), ids=lambda t: f"{t.address}{''.join(t.prefix)}")
def test_compiled_encoders_write_what_the_row_rules_write(table) -> None:
    """SentenceTable.encode (row encoders bound once, for the 200 Hz path) against encode_rows, the
    rules in full: rounding to zero without a sign, the invalid forms, sign letters, wrapped angles."""
    import dataclasses
    import random
    from seapath.io import nmea
    from seapath.io.codec import encode_rows
    rng = random.Random(7)
    values = [math.nan, 0.0, -0.0, 1e-9, -0.004, 0.004, -0.0051, 1.23456, -123.456, 6.2831, -3.1416, 359.999,
              1.7e9 + 0.123, math.inf, -math.inf]
    for _ in range(400):
        kw = {}
        for f in dataclasses.fields(table.message):
            if f.type in ("int", int) or "int" == str(f.type):
                kw[f.name] = rng.choice([0, 1, 2])
            elif "None" in str(f.type) and "int" in str(f.type):
                kw[f.name] = rng.choice([None, 0, 3])
            else:
                kw[f.name] = rng.choice(values) * rng.choice([1.0, 0.01, 100.0])
        msg = table.message(**kw)
        assert table.encode(msg) == nmea.sentence(",".join([table.address, *table.prefix,
                                                            *encode_rows(table.rows, msg)])), kw
