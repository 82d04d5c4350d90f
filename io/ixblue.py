"""iXblue / Exail "STD" attitude and heave: ``$PHTRO`` and ``$PHLIN`` field tables and codecs.

Reference: the iXblue STD formats (Octans "STD 1", PHINS), also read by Sonardyne.
iXblue's frame is x forward, y port, z up, so the signs differ from ours:

* ``$PHTRO,x.xx,a,y.yy,b``: pitch magnitude with ``M`` (bow up) or ``P`` (bow
  down); roll magnitude with ``T`` (port up) or ``B`` (port down). Our pitch is
  + bow up, so + ours -> ``M``; our roll is + port up -> ``T``.
* ``$PHLIN,x.xxx,y.yyy,z.zzz``: surge, sway, heave in m, heave **+ up**
  (inferred from PHOCT and the XV3 axis, **[U]**). seapath does not estimate
  surge and sway: they are empty fields (unknown), heave = − ours.

Invalid data: empty fields.
"""
from __future__ import annotations

from dataclasses import dataclass

from seapath.io.codec import DEG_PER_RAD, Field, SentenceTable, SignLetter


@dataclass(frozen=True)
class Phtro:
    """Pitch (+ bow up) and roll (+ port up) [rad]."""

    pitch: float
    roll: float


@dataclass(frozen=True)
class Phlin:
    """Surge, sway [m] (iXblue frame: + forward, + port) and heave [m, + down, ours]."""

    surge: float
    sway: float
    heave_down: float


PHTRO = SentenceTable("PHTRO", (), (
    SignLetter("pitch", DEG_PER_RAD, "%.2f", pos="M", neg="P", unit="deg", sign="M bow up, P bow down"),
    SignLetter("roll", DEG_PER_RAD, "%.2f", pos="T", neg="B", unit="deg", sign="T port up, B port down"),
), Phtro)

PHLIN = SentenceTable("PHLIN", (), (
    Field("surge", 1.0, "%.3f", "m", "+ forward"),
    Field("sway", 1.0, "%.3f", "m", "+ port (iXblue y axis)"),
    Field("heave_down", -1.0, "%.3f", "m", "+ up on the wire = - ours ([U])"),
), Phlin)
