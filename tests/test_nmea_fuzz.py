"""Fuzz the NMEA decoder: ~20k random and mutated lines, no exception, every line counted once."""
from __future__ import annotations

import dataclasses
import math
import random

import numpy as np

from seapath.io.nmea import checksum, sentence
from seapath.io.nmea_in import ROUTES, NmeaDecoder
from seapath.io.nmea_records import Decoded, Reason, Rejection

SEEDS = [
    "$INGGA,123456.00,6326.12340,N,01023.45670,E,2,12,0.8,12.34,M,39.87,M,1.2,0123*6A",
    "$INRMC,123456.00,A,6326.12340,N,01023.45670,E,10.50,120.10,140524,,,D,S*06",
    "$INVTG,120.10,T,,M,10.50,N,19.45,K,D*27",
    "$INHDT,123.45,T*14",
    "$INTHS,123.45,A*16",
    "$INROT,12.3,A*11",
    "$INZDA,123456.00,14,05,2024,00,00*75",
    "$INGST,123456.00,0.80,0.60,0.40,35.0,0.50,0.45,0.90*71",
    "$PSXN,20,0,0,0,0*3B",
    "$PSXN,23,2.50,-1.25,123.45,0.32*14",
    "$PSXN,24,0.50,-0.20,0.21,0.05*13",
    "$VDVBW,10.20,-0.30,A,10.45,-0.40,A,,V,,V*55",
    "$VWVHW,123.4,T,,M,10.20,N,18.89,K*75",
    "\\s:IN0001,n:42*31\\$INHDT,123.45,T*14",
]
TOKENS = ["", "", "0", "1", "-1", "2.5", "-0.0", "123456.00", "6326.12340", "01023.45670",
          "N", "S", "E", "W", "A", "V", "T", "M", "K", "D", "nan", "-inf", "1e9", "9" * 400,
          "359.99", "360.0", "361", "99", "6060.0", "240000", "999999", "310299", "x", ".", "+", "*"]
FORMATTERS = [k for k in ROUTES if "," not in k and not k.startswith("P")]


def _reframe(text: str) -> str:
    """Recompute the checksum so that a mutation reaches the field handlers."""
    start = text.find("$")
    star = text.rfind("*")
    if start < 0 or star <= start:
        return text
    body = text[start + 1:star]
    return f"{text[:start]}${body}*{checksum(body):02X}"


def _mutate(rng: random.Random, text: str) -> str:
    chars = list(text)
    for _ in range(rng.randint(1, 3)):
        op, pos = rng.random(), rng.randrange(len(chars) + 1)
        if op < 0.4 and chars:
            del chars[min(pos, len(chars) - 1)]
        elif op < 0.8:
            chars.insert(pos, rng.choice(",.-*$\\0123456789AVNT"))
        elif chars:
            chars[min(pos, len(chars) - 1)] = chr(rng.randrange(32, 127))
    out = "".join(chars)
    return _reframe(out) if rng.random() < 0.6 else out


def _structured(rng: random.Random) -> str:
    address = rng.choice(["GP", "IN", "HE", "VD", "VW", "GN"]) + rng.choice(FORMATTERS)
    if rng.random() < 0.1:
        address = "PSXN," + rng.choice(["20", "23", "24"])
    fields = [rng.choice(TOKENS).replace("*", "") for _ in range(rng.randint(0, 16))]
    body = ",".join([address, *fields])
    try:
        return sentence(body)
    except ValueError:
        return "$" + body


def _random_bytes(rng: random.Random) -> bytes:
    n = rng.randint(0, 120)
    if rng.random() < 0.5:
        return bytes(rng.randrange(256) for _ in range(n))
    return b"$" + bytes(rng.randrange(32, 127) for _ in range(n))


def _lines(rng: random.Random, n: int) -> list[bytes | str]:
    out: list[bytes | str] = []
    for _ in range(n):
        r = rng.random()
        if r < 0.2:
            out.append(_random_bytes(rng))
        elif r < 0.6:
            out.append(_mutate(rng, rng.choice(SEEDS)))
        else:
            line = _structured(rng)
            out.append((b"UdPbC\x00" + line.encode()) if rng.random() < 0.05 else line)
    return out


def _finite_or_nan(record: object) -> bool:
    for f in dataclasses.fields(record):          # type: ignore[arg-type]
        value = getattr(record, f.name)
        arr = np.asarray(value) if isinstance(value, (float, np.ndarray)) else None
        if arr is not None and np.isinf(arr).any():
            return False
    return True


def test_fuzz_no_exception_and_every_line_counted_once() -> None:
    rng = random.Random(20240514)
    lines = _lines(rng, 20_000)
    dec = NmeaDecoder()
    accepted = 0
    for i, line in enumerate(lines):
        result = dec.decode(line, float(i))
        assert isinstance(result, (Decoded, Rejection))
        if isinstance(result, Decoded):
            accepted += 1
            assert result.records and all(_finite_or_nan(r) for r in result.records), result
            for rec in result.records:
                for name in ("heading", "course", "orient"):
                    value = getattr(rec, name, math.nan)
                    assert math.isnan(value) or 0.0 <= value < 2 * math.pi, (line, rec)
                lat = getattr(rec, "lat", 0.0)
                assert abs(lat) <= math.pi / 2
        else:
            assert result.message and isinstance(result.reason, Reason)
    assert dec.total == len(lines)
    assert dec.counts["accepted"] == accepted
    assert set(dec.counts) <= {"accepted", *(r.value for r in Reason)}
    # the fuzz reaches every stage: framing, routing, field checks, and acceptance
    for key in ("accepted", "garbled", "bad_checksum", "unknown_sentence", "too_few_fields",
                "bad_field", "invalid_data", "non_finite"):
        assert dec.counts[key] > 0, dec.counts
