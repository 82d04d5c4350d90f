"""Simulator helpers shared by the processor tests: the default configuration on a simulated transit."""
from __future__ import annotations

from dataclasses import replace
from typing import Any, Iterator


def transit_processor(seed: int, smoother: str, defer_motion: bool) -> tuple[Any, Any, Any, Any]:
    """``(source, processor, nmea_decoder, gnss_assembler)`` for the simulated transit, as the daemon builds them."""
    from seapath import config as config_mod
    from seapath.io.nmea_in import NmeaDecoder, NmeaGnssAssembler
    from seapath.service.processor import Processor, RunOptions
    from seapath.service.sources import SimulatorSource

    cfg = config_mod.Config()
    src = SimulatorSource(replace(cfg.source, scenario="transit", seed=seed))
    proc = Processor(src.adjust_config(cfg), None, smoother=smoother, run=RunOptions(defer_motion=defer_motion))
    return src, proc, NmeaDecoder(), NmeaGnssAssembler()


def blocks(src: Any, dec: Any, asm: Any, seconds: float, line_delay_s: float = 0.0) -> Iterator[tuple[Any, list]]:
    """The source's blocks over its first ``seconds``, each with its NMEA lines decoded (dated
    ``line_delay_s`` after their epoch, as if received then)."""
    t0 = None
    while True:
        b = src.next_block()
        t0 = float(b.imu.t[0]) if t0 is None else t0
        if b.imu.t[0] - t0 >= seconds:
            return
        yield b, [e for t, line in b.lines for e in asm.feed(dec.decode(line, t + line_delay_s))]
