"""In-suite fuzz of every decoder (the million-string run: ``python -m benchmarks.fuzz_decoders``)."""
from __future__ import annotations

from benchmarks.fuzz_decoders import TEXT_CODECS, run


def test_every_decoder_survives_random_and_mutated_bytes_and_counts_each_input() -> None:
    res = run(count=30_000, seed=7)
    assert set(res) == {"nmea", "imu_frame", *TEXT_CODECS}
    for name, r in res.items():
        assert r["accepted"] + r["rejected"] >= r["inputs"] or name == "imu_frame", (name, r)
        assert r["rejected"] > 0, name                        # the fuzz reaches the rejection paths
        assert r["accepted"] > 0 or name in ("em3000",), name  # ... and mutations that stay valid
    assert res["imu_frame"]["garbage_bytes"] > 0 and res["imu_frame"]["accepted"] > 0
