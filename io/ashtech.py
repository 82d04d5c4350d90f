"""``$PASHR`` attitude sentence (NovAtel SPAN, Applanix POS MV, Trimble): field table and codec.

Problem: many hydrographic packages take attitude as ``$PASHR``, but no vendor
text states its sign conventions (the vendor manuals describe the fields, not the
signs: undocumented). We follow the Applanix vessel frame (x forward, y starboard,
z down): roll + port up (= + starboard down, ours), pitch + bow up (ours).
The heave sign is not documented anywhere: it is **+ up by default** (as the
reference's worked example) and selectable per output port
(``[[output]] pashr_heave_positive = "down"``), to be checked against the
receiving software.

``$PASHR,hhmmss.sss,HHH.HH,T,sRRR.RR,sPPP.PP,shhh.hh,r.rrr,p.ppp,h.hhh,Q,S``;
field 10 is the aiding/GNSS quality (seapath: 0 no position, 1 GNSS,
2 RTK fixed, the NovAtel reading) and 11 the INS status (0 not aligned,
1 aligned). Invalid data: the EvoLogics "empty" form
``$PASHR,,,,,,,,,,0,0*74`` (every value empty, flags 0).

Not to be confused with Ashtech's ``$PASHR,<type>,...`` responses: this codec
requires a time (or empty) in field 1 and ``T`` (or empty) in field 3.
Never feed PASHR to gpsd 3.22: it stops all TPV output (reference §6.1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from seapath.io.codec import DEG_PER_RAD, Field, Literal, SentenceTable

NAN = math.nan


@dataclass(frozen=True)
class Pashr:
    """Attitude: UTC [s since 1970, decoded: s of day], angles [rad], heave [m], sigmas [rad].

    ``heave`` is in the sign of the table used (``PASHR`` + up, ``PASHR_HEAVE_DOWN`` + down).
    """

    utc: float
    heading: float
    roll: float
    pitch: float
    heave: float
    sigma_roll: float
    sigma_pitch: float
    sigma_heading: float
    aiding: int | None
    status: int | None


def _rows(heave_scale: float, heave_sign: str) -> tuple:
    return (
        Field("utc", fmt="%.3f", unit="hhmmss.sss", kind="utc"),
        Field("heading", DEG_PER_RAD, "%.2f", "deg true", "0-359.99", kind="heading"),
        Literal("T", with_attr="heading"),
        Field("roll", DEG_PER_RAD, "%+.2f", "deg", "+ port up (= ours), sign always printed", lo=-180, hi=180),
        Field("pitch", DEG_PER_RAD, "%+.2f", "deg", "+ bow up (= ours), sign always printed", lo=-90, hi=90),
        Field("heave", heave_scale, "%+.2f", "m", heave_sign, lo=-99.99, hi=99.99),
        Field("sigma_roll", DEG_PER_RAD, "%.3f", "deg", "1 sigma", lo=0),
        Field("sigma_pitch", DEG_PER_RAD, "%.3f", "deg", "1 sigma", lo=0),
        Field("sigma_heading", DEG_PER_RAD, "%.3f", "deg", "1 sigma", lo=0),
        Field("aiding", fmt="%d", kind="int", sign="0 none, 1 GNSS, 2 RTK fixed"),
        Field("status", fmt="%d", kind="int", sign="0 not aligned, 1 aligned"),
    )


# heave in the message is the wire quantity itself (+ up here); composers convert from + down.
PASHR = SentenceTable("PASHR", (), _rows(1.0, "+ up (default; [U])"), Pashr)
INVALID = Pashr(math.nan, NAN, NAN, NAN, NAN, NAN, NAN, NAN, 0, 0)
