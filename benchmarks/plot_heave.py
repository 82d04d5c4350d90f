"""Plot true, real-time and delayed heave for one benchmark seaway (PNG).

Runs one case of :mod:`benchmarks.heave` (same vessel, MEMS grade, no GNSS,
the default and the auto configuration on the same data) and draws, for a
window late in the run, the true heave at the IMU, the real-time heave of both
configurations and the delayed heave plotted at the epoch it refers to
(``t - delay``), and below it their errors over the whole scored span.
matplotlib is needed only here (``pip install -e '.[report]'``).

    python -m benchmarks.plot_heave [--case "long sea"] [--duration 1500] [--window 120] [--out FILE]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks.common import rms
from benchmarks.heave import CASES, RESULTS, case_scenario, configs, simulate


def _figure(sol: dict, tr, name: str, window: float, settle: float, out: Path) -> None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SystemExit("plot_heave needs matplotlib: pip install -e '.[report]'") from None
    auto, manual = sol["auto"], sol["manual"]
    mo = auto.motion
    t_end = tr.t[-1] - 160.0                              # the delayed heave reaches here
    win = (tr.t >= t_end - window) & (tr.t <= t_end)
    dl = np.isfinite(mo.delayed_heave) & (mo.delayed_t >= t_end - window) & (mo.delayed_t <= t_end)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(11, 7.5), height_ratios=(3, 2))
    ax1.plot(tr.t[win], tr.heave[win], "k", lw=2.2, label="true")
    ax1.plot(tr.t[win], manual.heave[win], color="tab:orange", lw=1, label="real time, default (18 s)")
    ax1.plot(tr.t[win], auto.heave[win], color="tab:blue", lw=1, label="real time, auto")
    ax1.plot(mo.delayed_t[dl], mo.delayed_heave[dl], "--", color="tab:green", lw=1.2,
             label="delayed, at its epoch t - delay")
    ax1.set_ylabel("heave at the IMU [m, + down]")
    ax1.set_title(f"{name}: MEMS accelerometers, no GNSS")
    ax1.legend(loc="upper right", fontsize=8)
    ax1.grid(alpha=0.3)
    m = tr.t >= tr.t[0] + settle
    ep = np.isfinite(mo.delayed_heave) & (mo.delayed_t >= tr.t[0] + settle - 150.0)
    e_dl = mo.delayed_heave[ep] - np.interp(mo.delayed_t[ep], tr.t, tr.heave)
    for s, label, color in ((manual, "real time, default", "tab:orange"), (auto, "real time, auto", "tab:blue")):
        e = s.heave[m] - tr.heave[m]
        ax2.plot(tr.t[m], 100 * e, color=color, lw=0.8, label=f"{label}: RMS {100 * rms(e):.1f} cm")
    ax2.plot(mo.delayed_t[ep], 100 * e_dl, color="tab:green", lw=0.8, label=f"delayed: RMS {100 * rms(e_dl):.1f} cm")
    ax2.set_xlabel("time [s] (delayed: the epoch it refers to)")
    ax2.set_ylabel("error [cm]")
    ax2.legend(loc="upper right", fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="long sea", help="a benchmark case whose name contains this text")
    ap.add_argument("--duration", type=float, default=1500.0)
    ap.add_argument("--settle", type=float, default=900.0)
    ap.add_argument("--window", type=float, default=120.0, help="seconds shown in the upper panel")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=RESULTS / "heave.png")
    a = ap.parse_args()
    matches = [c for c in CASES if a.case in c[0]]
    if not matches:
        raise SystemExit(f"no case contains {a.case!r}; cases: {', '.join(c[0] for c in CASES)}")
    name, hs, tp, gamma, swell = matches[0]
    scn = case_scenario(hs, tp, gamma, swell, a.seed)
    sols, tr, _ = simulate(scn, a.duration, configs(scn))
    _figure(sols, tr, name, a.window, a.settle, a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
