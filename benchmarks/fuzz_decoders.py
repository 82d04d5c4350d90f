"""Fuzz every input and telegram decoder with random and mutated byte strings.

Problem: a decoder that raises on one odd byte string can stop navigation at
sea. Every decoder here must return a message or a counted rejection for any
input. This runs ``--count`` strings (default one million) split over the
decoders, a third random bytes, two thirds mutations of valid telegrams
(bytes deleted, inserted, flipped; for text, checksums often recomputed so the
mutation reaches the field parsers), and checks: no exception escapes, each
input is counted exactly once (accepted or one rejection reason), and no
decoder fell back on its internal-error path.

    python -m benchmarks.fuzz_decoders [--count 1000000] [--seed 1]

prints a table (inputs, accepted, rejected per decoder, seconds) and writes
``benchmarks/results/fuzz_decoders.json``. ``tests/test_io_fuzz.py`` runs the
same code on a small count.
"""
from __future__ import annotations

import argparse
import json
import platform
import random
import time
from pathlib import Path
from typing import Any, Callable

from seapath.io import ashtech, em_attitude, iec450, ixblue, psxn, rdi, tss1
from seapath.io.codec import CountingDecoder
from seapath.io.imu_frame import ImuFrameDecoder, ImuFrameEncoder
from seapath.io.nmea import checksum
from seapath.io.nmea_in import NmeaDecoder
from seapath.io.nmea_records import Decoded, Rejection

RESULTS = Path(__file__).resolve().parent / "results"

NMEA_SEEDS = [
    b"$INGGA,123456.00,6326.12340,N,01023.45670,E,2,12,0.8,12.34,M,39.87,M,1.2,0123*6A",
    b"$INRMC,123456.00,A,6326.12340,N,01023.45670,E,10.50,120.10,140524,,,D,S*06",
    b"$INVTG,120.10,T,,M,10.50,N,19.45,K,D*27", b"$INHDT,123.45,T*14", b"$INTHS,123.45,A*16",
    b"$INROT,12.3,A*11", b"$INZDA,123456.00,14,05,2024,00,00*75",
    b"$INGST,123456.00,0.80,0.60,0.40,35.0,0.50,0.45,0.90*71",
    b"$VDVBW,10.20,-0.30,A,10.45,-0.40,A,,V,,V*55", b"$VWVHW,123.4,T,,M,10.20,N,18.89,K*75",
    b"UdPbC\x00\\s:IN0001,n:42*31\\$INHDT,123.45,T*14",
]
TEXT_CODECS: dict[str, tuple[Callable[[bytes], Any], bytes]] = {
    "psxn20": (psxn.PSXN20.decode, b"$PSXN,20,0,0,0,0*3B"),
    "psxn21": (psxn.PSXN21.decode, b"$PSXN,21,1*27"),
    "psxn22": (psxn.PSXN22.decode, b"$PSXN,22,0.12,0.03*11"),
    "psxn23": (psxn.PSXN23.decode, b"$PSXN,23,2.50,-1.25,123.45,0.32*14"),
    "psxn24": (psxn.PSXN24.decode, b"$PSXN,24,0.50,-0.20,0.21,0.05*13"),
    "pashr": (ashtech.PASHR.decode, b"$PASHR,123456.000,123.45,T,+2.50,-1.25,-0.32,0.020,0.020,0.050,2,1*3B"),
    "prdid": (rdi.PRDID.decode, b"$PRDID,-001.25,+002.50,123.45*7F"),
    "phtro": (ixblue.PHTRO.decode, b"$PHTRO,1.25,P,2.50,T*54"),
    "phlin": (ixblue.PHLIN.decode, b"$PHLIN,0.000,0.000,-0.320*7D"),
    "tss1": (tss1.decode, b":000000 -0032F 0250 -0125"),
    "em3000": (em_attitude.decode, bytes.fromhex("90 90 FA 00 83 FF E0 FF 39 30")),
    "iec450": (iec450.parse, b"UdPbC\x00\\s:IN0001,n:43,c:1715690096*47\\$INTHS,123.45,A*16\r\n"),
}


def _reframe(b: bytes) -> bytes:
    start, star = b.find(b"$"), b.rfind(b"*")
    if start < 0 or star <= start:
        return b
    body = b[start + 1:star]
    try:
        return b[:start + 1] + body + b"*%02X" % checksum(body.decode("latin-1"))
    except UnicodeError:                               # pragma: no cover
        return b


def mutate(rng: random.Random, seed: bytes, text: bool) -> bytes:
    b = bytearray(seed)
    for _ in range(rng.randint(1, 4)):
        pos = rng.randrange(len(b) + 1)
        op = rng.random()
        if op < 0.35 and b:
            del b[min(pos, len(b) - 1)]
        elif op < 0.7:
            b.insert(pos, rng.choice(b",.-+*$\\0123456789AVNTEFPM \x00\xff") if text else rng.randrange(256))
        elif b:
            b[min(pos, len(b) - 1)] = rng.randrange(256)
    out = bytes(b)
    return _reframe(out) if text and rng.random() < 0.6 else out


def random_bytes(rng: random.Random, n_max: int = 120) -> bytes:
    n = rng.randint(0, n_max)
    if rng.random() < 0.5:
        return rng.randbytes(n)
    return b"$" + bytes(rng.randrange(32, 127) for _ in range(n))


def strings(rng: random.Random, seeds: list[bytes], text: bool):
    while True:
        yield random_bytes(rng) if rng.random() < 1 / 3 else mutate(rng, rng.choice(seeds), text)


def fuzz_nmea(n: int, rng: random.Random) -> dict[str, Any]:
    dec, gen = NmeaDecoder(), strings(rng, NMEA_SEEDS, True)
    for i in range(n):
        r = dec.decode(next(gen), float(i))
        assert isinstance(r, (Decoded, Rejection))
    assert dec.total == n
    return {"inputs": n, "accepted": dec.counts["accepted"], "rejected": n - dec.counts["accepted"],
            "reasons": dict(dec.counts)}


def fuzz_imu_frames(n: int, rng: random.Random) -> dict[str, Any]:
    enc = ImuFrameEncoder()
    seeds = [enc.encode(0.005 * k, (1e-4, 2e-4, -3e-4), (0.0, 0.0, -0.049), 20.0, (1e-5, 0.0, 4e-5))
             for k in range(64)]
    dec, gen, outputs = ImuFrameDecoder(), strings(rng, seeds, False), 0
    for i in range(n):
        blob = next(gen)
        if i % 5 == 0:
            blob += seeds[i % 64]
        outputs += len(dec.feed(blob, float(i)))
    assert dec.total == outputs                      # every frame and every garbage run counted once
    return {"inputs": n, "accepted": dec.counts["accepted"], "rejected": outputs - dec.counts["accepted"],
            "reasons": dict(dec.counts), **dec.stats}


def fuzz_codec(name: str, n: int, rng: random.Random) -> dict[str, Any]:
    decode, seed = TEXT_CODECS[name]
    dec = CountingDecoder(decode, name)
    gen = strings(rng, [seed], name not in ("em3000",))
    for _ in range(n):
        dec.decode(next(gen))
    assert dec.total == n and dec.internal_errors == 0, (name, dec.internal_errors)
    return {"inputs": n, "accepted": dec.counts["accepted"], "rejected": n - dec.counts["accepted"],
            "reasons": dict(dec.counts)}


def run(count: int, seed: int = 1) -> dict[str, dict[str, Any]]:
    """Fuzz all decoders with ``count`` strings in total; returns per-decoder results with seconds."""
    names = ["nmea", "imu_frame", *TEXT_CODECS]
    share = {"nmea": 0.3, "imu_frame": 0.2}
    rest = (1.0 - sum(share.values())) / len(TEXT_CODECS)
    sizes = {name: max(1, int(count * share.get(name, rest))) for name in names}
    sizes["nmea"] += max(0, count - sum(sizes.values()))          # the total is exactly ``count``
    out: dict[str, dict[str, Any]] = {}
    for k, name in enumerate(names):
        n = sizes[name]
        rng = random.Random(seed * 1000 + k)
        t0 = time.perf_counter()
        if name == "nmea":
            res = fuzz_nmea(n, rng)
        elif name == "imu_frame":
            res = fuzz_imu_frames(n, rng)
        else:
            res = fuzz_codec(name, n, rng)
        res["seconds"] = time.perf_counter() - t0
        out[name] = res
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--count", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    t0 = time.perf_counter()
    res = run(args.count, args.seed)
    total = time.perf_counter() - t0
    print(f"{'decoder':10s} {'inputs':>9s} {'accepted':>9s} {'rejected':>9s} {'seconds':>8s}")
    for name, r in res.items():
        print(f"{name:10s} {r['inputs']:9d} {r['accepted']:9d} {r['rejected']:9d} {r['seconds']:8.2f}")
    n = sum(r["inputs"] for r in res.values())
    print(f"{'total':10s} {n:9d} {'':9s} {'':9s} {total:8.2f}   no exception escaped; every input counted")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "fuzz_decoders.json").write_text(json.dumps(
        {"count": n, "seed": args.seed, "seconds": total, "python": platform.python_version(), "decoders": res},
        indent=2) + "\n")


if __name__ == "__main__":
    main()
