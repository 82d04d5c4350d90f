"""The publisher: each output port's telegrams on the sensor time base.

Problem: every ``[[output]]`` port has its own telegrams, rates and options (talker,
invalid-data form, roll definition, heave sign), and they must go out on the sensor
time base, one set per period, without bursting after a stall. :class:`Publisher`
schedules each port's telegrams (``rate_hz``, and ``low_rate_hz`` for
``low_rate_telegrams``), composes them from the snapshot
(:mod:`seapath.outputs.telegrams`) and hands their bytes to the port
(:mod:`seapath.io.ports`, the transports). :func:`check_section` holds the
configuration checks that need the telegram list.
"""
from __future__ import annotations

import math
import sys
from typing import Any, TextIO

from seapath.config import ConfigError, OutputSection
from seapath.io import iec450
from seapath.io.ports import Iec450Port, OutputPort, open_port
from seapath.outputs.telegrams import NOT_NMEA, TELEGRAMS, PortOptions, TelegramContext, compose_telegrams


def check_section(section: OutputSection) -> None:
    """Configuration checks that need the telegram list (raises ConfigError)."""
    names = (*section.telegrams, *section.low_rate_telegrams)
    bad = [n for n in names if n not in TELEGRAMS]
    if bad:
        raise ConfigError(f"[[output]] telegrams: unknown {', '.join(bad)}; expected some of {', '.join(TELEGRAMS)}")
    if section.kind == "iec450" and set(names) & NOT_NMEA:
        raise ConfigError(f"[[output]] kind iec450 carries NMEA sentences only, found "
                          f"{', '.join(sorted(set(names) & NOT_NMEA))}")
    if section.iec450_group and section.iec450_group not in iec450.GROUPS:
        raise ConfigError(f"[[output]] iec450_group: expected one of {', '.join(iec450.GROUPS)}, "
                          f"found {section.iec450_group!r}")
    if section.kind in ("file", "serial") and not section.path:
        raise ConfigError(f"[[output]] kind {section.kind} needs path")


def open_output(section: OutputSection, stdout: TextIO | None = None) -> OutputPort:
    """The section's port, once its configuration passed :func:`check_section`."""
    check_section(section)
    return open_port(section, stdout or sys.stdout)


class Publisher:
    """All output ports with their schedules on the sensor time base."""

    def __init__(self, sections: tuple, stdout: TextIO | None = None) -> None:
        self.ports = [open_output(o, stdout) for o in sections]
        self.options = [PortOptions(o.talker, o.invalid_data, o.roll_definition, o.pashr_heave_positive)
                        for o in sections]
        self._next = [[math.nan, math.nan] for _ in sections]
        self._first = [[True, True] for _ in sections]
        self.emitted = 0          # telegram sets sent, all ports
        # per port: (telegrams, rate) at the port rate and at the low rate
        self._schedules = [tuple((names, rate) for names, rate in (
            (tuple(n for n in o.telegrams if n not in set(o.low_rate_telegrams)), o.rate_hz),
            (tuple(o.low_rate_telegrams), o.low_rate_hz))) for o in sections]

    MAX_CATCH_UP_S = 0.5      # behind by more (a stall), or time went back: restart the schedule

    def publish(self, s: Any, gyro_bias_b: tuple = (math.nan,) * 3) -> int:
        """Send every telegram that fell due up to the snapshot's time ``s.t``; returns how many sets.

        A block of samples makes up the sets that fell due within it (one block of the
        simulator); after a stall or a backward jump of the time base the schedule starts
        again at ``s.t`` rather than bursting. A quarter period of tolerance keeps a port
        at the sample rate from skipping a sample on rounding.
        """
        if not math.isfinite(s.t):
            return 0
        sent = 0
        for i, (port, opt) in enumerate(zip(self.ports, self.options)):
            for k, (names, rate) in enumerate(self._schedules[i]):
                if not names:
                    continue
                period, nxt = 1.0 / rate, self._next[i][k]
                if math.isnan(nxt) or not (s.t - self.MAX_CATCH_UP_S <= nxt <= s.t + self.MAX_CATCH_UP_S + period):
                    nxt = s.t
                while nxt <= s.t + 0.25 * period:
                    self._emit(i, k, port, names, s, opt, gyro_bias_b)
                    nxt += period
                    sent += 1
                self._next[i][k] = nxt
        self.emitted += sent
        return sent

    def _emit(self, i: int, k: int, port: OutputPort, names: tuple, s: Any, opt: PortOptions,
              bias: tuple) -> None:
        ctx = TelegramContext(bias, self._first[i][k])
        self._first[i][k] = False
        if isinstance(port, Iec450Port):
            port.utc = s.utc
        port.write([t.data for t in compose_telegrams(names, s, opt, ctx)])

    def health(self) -> dict[str, Any]:
        return {p.describe(): p.health() for p in self.ports}

    def close(self) -> None:
        for p in self.ports:
            p.close()
