"""RDI ``$PRDID`` attitude (Seapath format 10): field table and codec.

``$PRDID,sPPP.PP,sRRR.RR,HHH.HH``: pitch (+ bow up), roll, heading
[0, 360). Reference: Teledyne RD Instruments' ``$PRDID`` description. The roll sign is
**[U]** (the vendor text repeats the pitch wording); seapath writes roll
+ port up (= ours, the Seapath family convention) and the sentence with a
checksum (pynmea2's sample has one). Invalid data: every field empty.
"""
from __future__ import annotations

from dataclasses import dataclass

from seapath.io.codec import DEG_PER_RAD, Field, SentenceTable


@dataclass(frozen=True)
class Prdid:
    """Pitch, roll, heading [rad]; nan = unknown."""

    pitch: float
    roll: float
    heading: float


PRDID = SentenceTable("PRDID", (), (
    Field("pitch", DEG_PER_RAD, "%+07.2f", "deg", "+ bow up", lo=-90, hi=90),
    Field("roll", DEG_PER_RAD, "%+07.2f", "deg", "+ port up ([U], Seapath family)", lo=-180, hi=180),
    Field("heading", DEG_PER_RAD, "%06.2f", "deg true", "0-359.99", kind="heading"),
), Prdid)
