"""Report of a solution file: PNG plots and a one-page HTML summary.

Problem: after a sea trial or a replay, an engineer wants to see at a glance
what the unit did: attitude, real-time against delayed heave, the track, the
estimated standard deviations, the attitude status, the GGA quality and the
health of each sensor over time, and, when the truth is known (simulator
``truth.csv``), the errors against it. ``seapath report`` draws these from the
solution CSV (format: :mod:`seapath.outputs.solution`), the smoother's lagged estimates
``<solution>-delayed.csv`` when it lies beside it, and an optional truth file.

Assumptions: the solution and truth files are CSV with a header row, ``t`` in
seconds strictly increasing, empty fields unknown (NaN). Columns the plots use
must be numbers; ``status`` and any ``health_*`` column hold state names
(LEVELLING/ALIGNING/NOMINAL; ABSENT/ALIGNING/NOMINAL/DEGRADED/INVALID). Truth is
interpolated to the solution epochs (heading unwrapped). Errors are scored over
the epochs where ``status`` is NOMINAL, heave also only where ``heave_settled``
is 1 (when the column exists); heading errors are wrapped to [-180, 180) deg;
the horizontal error uses the WGS-84 radii of curvature at the true latitude.

matplotlib (the optional extra ``seapath[report]``) is imported here only, with
the Agg backend through :class:`matplotlib.figure.Figure` (no pyplot state), so
the shipboard daemon never needs it.

    seapath report SOLUTION.csv [--truth truth.csv] --out DIR
"""
from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from seapath.errors import InputFormatError, SeapathError
from seapath.fusion.types import Status

Columns = dict[str, np.ndarray]
NUMERIC = ("t", "lat", "lon", "h", "roll", "pitch", "heading", "heave", "sigma_roll", "sigma_pitch", "sigma_heading",
           "sigma_horizontal", "quality", "delayed_t", "delayed_heave", "heave_settled")
TRUTH_REQUIRED = ("t", "lat", "lon", "roll", "pitch", "heading", "heave")
SOLUTION_REQUIRED = ("t", "lat", "lon", "roll", "pitch", "heading", "heave", "status")
A_WGS84, E2_WGS84 = 6378137.0, 6.69437999014e-3
MAX_POINTS = 20000                     # per plotted line; statistics use every epoch
STATE_COLOURS = {"NOMINAL": "#2ca02c", "ALIGNING": "#ff7f0e", "LEVELLING": "#e6c619", "DEGRADED": "#d95f02",
                 "INVALID": "#d62728", "ABSENT": "#9e9e9e", "": "#e0e0e0"}
QUALITY_NAMES = {0: "0 invalid", 1: "1 GPS", 2: "2 DGPS", 3: "3 PPS", 4: "4 RTK fixed", 5: "5 RTK float",
                 6: "6 dead reckoning", 7: "7 manual", 8: "8 simulator"}
QUALITY_COLOURS = {0: "#d62728", 1: "#1f77b4", 2: "#17becf", 4: "#2ca02c", 5: "#98df8a", 6: "#ff7f0e"}
LEGEND = {"loc": "upper left", "bbox_to_anchor": (1.0, 1.0), "fontsize": 8}      # beside the axes
ERROR_UNITS = {"roll": "deg", "pitch": "deg", "heading": "deg", "heave": "m", "horizontal": "m"}


@dataclass
class Report:
    """What :func:`write_report` wrote, and the figures of its summary table."""

    out_dir: Path
    images: list[Path] = field(default_factory=list)
    html: Path | None = None
    summary: dict[str, Any] = field(default_factory=dict)


# ------------------------------------------------------------------ reading


def _is_text(name: str) -> bool:
    return name == "status" or name.startswith("health_")


def _split_rows(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """Header and (line number, fields) of each data row; wrong field counts are errors."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise SeapathError(f"{path}: cannot read: {e.strerror or e}") from e
    if not lines or not lines[0].strip():
        raise InputFormatError("expected a CSV header row (t,...), found an empty file", str(path), 1)
    header = [h.strip() for h in lines[0].split(",")]
    rows = []
    for no, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split(",")
        if len(fields) != len(header):
            raise InputFormatError(f"expected {len(header)} comma-separated fields, found {len(fields)}",
                                   str(path), no, line)
        rows.append((no, fields))
    return header, rows


def _numeric(rows: list[tuple[int, list[str]]], j: int) -> np.ndarray | None:
    """Column ``j`` as floats (empty -> nan), or None if some field is not a number."""
    text = np.array([f[j].strip() for _, f in rows], dtype=object)
    text[text == ""] = "nan"
    try:
        return text.astype(float)
    except ValueError:
        return None


def _bad_number(path: Path, name: str, rows: list[tuple[int, list[str]]], j: int) -> InputFormatError:
    for no, f in rows:
        try:
            float(f[j] or "nan")
        except ValueError:
            return InputFormatError(f"column {name!r}: expected a number or an empty field, found {f[j]!r}",
                                    str(path), no, ",".join(f))
    return InputFormatError(f"column {name!r}: expected numbers", str(path))


def read_csv(path: str | Path, required: tuple[str, ...]) -> Columns:
    """A CSV file with a header as columns: floats (nan for empty) and, for states, strings.

    Columns in :data:`NUMERIC` or ``required`` must be numbers; other columns
    that do not parse are kept as text. ``t`` must be finite and increase.
    """
    path = Path(path)
    header, rows = _split_rows(path)
    missing = [c for c in required if c not in header]
    if missing:
        raise InputFormatError(f"expected columns {', '.join(missing)} in the header, found {','.join(header)}",
                               str(path), 1)
    if not rows:
        raise InputFormatError("expected at least one data row after the header, found none", str(path))
    out: Columns = {}
    for j, name in enumerate(header):
        col = None if _is_text(name) else _numeric(rows, j)
        if col is None and (name in NUMERIC or name in required) and not _is_text(name):
            raise _bad_number(path, name, rows, j)
        out[name] = col if col is not None else np.array([f[j].strip() for _, f in rows])
    _check_time(path, out["t"], rows)
    return out


def _check_time(path: Path, t: np.ndarray, rows: list[tuple[int, list[str]]]) -> None:
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        no, f = rows[bad[0]]
        raise InputFormatError("column 't': expected a time in seconds, found an empty field", str(path), no,
                               ",".join(f))
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        no, f = rows[back[0] + 1]
        raise InputFormatError(f"column 't': expected times that increase, found {t[back[0] + 1]} after "
                               f"{t[back[0]]}", str(path), no, ",".join(f))


def read_delayed(solution_path: Path) -> Columns | None:
    """The smoother's lagged estimates beside the solution (``<solution>-delayed.csv``), if any."""
    p = solution_path.with_name(solution_path.stem + "-delayed" + solution_path.suffix)
    return read_csv(p, ("t", "lat", "lon", "roll", "pitch", "heading")) if p.is_file() else None


# ------------------------------------------------------------------ errors and summary


def local_en(lat_deg: np.ndarray, lon_deg: np.ndarray, lat0_deg: Any, lon0_deg: Any) -> tuple[np.ndarray,
                                                                                             np.ndarray]:
    """East and north [m] of (lat, lon) from (lat0, lon0) [deg], WGS-84 radii of curvature at ``lat0``.

    ``lat0``/``lon0`` may be scalars (a track from its first fix) or arrays of
    the shape of ``lat`` (an error against truth, epoch by epoch).
    """
    phi0 = np.radians(lat0_deg)
    s2 = np.sin(phi0) ** 2
    r_n = A_WGS84 / np.sqrt(1.0 - E2_WGS84 * s2)
    r_m = r_n * (1.0 - E2_WGS84) / (1.0 - E2_WGS84 * s2)
    dlon = (np.asarray(lon_deg) - lon0_deg + 180.0) % 360.0 - 180.0
    return np.radians(dlon) * r_n * np.cos(phi0), np.radians(np.asarray(lat_deg) - lat0_deg) * r_m


def wrap_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


def truth_at(truth: Columns, t: np.ndarray) -> Columns:
    """Truth interpolated to times ``t`` (nan outside its span; heading unwrapped then wrapped)."""
    out = {}
    for name in ("lat", "lon", "roll", "pitch", "heave"):
        out[name] = np.interp(t, truth["t"], truth[name], left=np.nan, right=np.nan)
    hdg = np.degrees(np.unwrap(np.radians(truth["heading"])))
    out["heading"] = np.interp(t, truth["t"], hdg, left=np.nan, right=np.nan) % 360.0
    return out


def errors_vs_truth(sol: Columns, truth: Columns) -> Columns:
    """Solution minus truth at the solution epochs: roll, pitch, heading [deg], heave, horizontal [m]."""
    tr = truth_at(truth, sol["t"])
    e, n = local_en(sol["lat"], sol["lon"], tr["lat"], tr["lon"])
    return {"roll": sol["roll"] - tr["roll"], "pitch": sol["pitch"] - tr["pitch"],
            "heading": wrap_deg(sol["heading"] - tr["heading"]), "heave": sol["heave"] - tr["heave"],
            "horizontal": np.hypot(e, n)}


def score_masks(sol: Columns) -> dict[str, np.ndarray]:
    """Epochs scored per quantity: NOMINAL; heave also settled (if the solution says)."""
    nominal = sol["status"] == Status.NOMINAL
    heave = nominal & (sol["heave_settled"] == 1) if "heave_settled" in sol else nominal
    return {q: (heave if q == "heave" else nominal) for q in ERROR_UNITS}


def rms_max(x: np.ndarray) -> tuple[float, float, int]:
    """RMS and largest magnitude of the finite values of ``x``, and their count (nan, nan, 0 if none)."""
    x = x[np.isfinite(x)]
    if not x.size:
        return math.nan, math.nan, 0
    return float(np.sqrt(np.mean(x**2))), float(np.max(np.abs(x))), int(x.size)


def fractions(labels: np.ndarray) -> dict[str, float]:
    """Fraction of epochs per label, largest first (epochs are uniform in time at the IMU rate)."""
    names, counts = np.unique(labels, return_counts=True)
    order = np.argsort(-counts)
    return {str(names[i]): float(counts[i] / labels.size) for i in order}


def quality_labels(q: np.ndarray) -> np.ndarray:
    return np.array([QUALITY_NAMES.get(int(x), f"{int(x)}") if math.isfinite(x) else "none" for x in q])


def state_strips(sol: Columns) -> dict[str, np.ndarray]:
    """The state-over-time rows: ``status``, GGA ``quality`` and every ``health_*`` column."""
    strips = {"status": sol["status"].astype(str)}
    if "quality" in sol:
        strips["quality"] = quality_labels(sol["quality"])
    for name, col in sol.items():
        if name.startswith("health_"):
            strips[name] = col.astype(str)
    return strips


def summarise(sol: Columns, errors: Columns | None) -> dict[str, Any]:
    t = sol["t"]
    nominal = np.flatnonzero(sol["status"] == Status.NOMINAL)
    out: dict[str, Any] = {"epochs": int(t.size), "duration_s": float(t[-1] - t[0]),
                           "time_to_nominal_s": float(t[nominal[0]] - t[0]) if nominal.size else None,
                           "fractions": {k: fractions(v) for k, v in state_strips(sol).items()}}
    if errors is not None:
        masks = score_masks(sol)
        out["errors"] = {q: dict(zip(("rms", "max", "epochs"), rms_max(errors[q][masks[q]]))) for q in ERROR_UNITS}
    return out


# ------------------------------------------------------------------ plots


def _figure_class() -> Any:
    """matplotlib's Figure (Agg rendering), or a clear error naming the extra to install."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        from matplotlib.figure import Figure
    except ImportError as e:
        raise SeapathError("seapath report needs matplotlib, which is not installed; expected it from "
                           "pip install 'seapath[report]'") from e
    return Figure


def _thin(n: int) -> slice:
    return slice(None, None, max(1, math.ceil(n / MAX_POINTS)))


def _axes(rows: int, height: float = 2.2) -> tuple[Any, list[Any]]:
    fig = _figure_class()(figsize=(11, 1.0 + height * rows), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0].tolist()
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    return fig, axes


def plot_attitude(sol: Columns, truth: Columns | None, delayed: Columns | None) -> Any:
    fig, axes = _axes(3)
    k = _thin(sol["t"].size)
    for ax, name in zip(axes, ("roll", "pitch", "heading")):
        ax.plot(sol["t"][k], sol[name][k], lw=0.8, label="real-time")
        if delayed is not None:
            ax.plot(delayed["t"], delayed[name], ".", ms=2, label="delayed (smoother)")
        if truth is not None:
            kt = _thin(truth["t"].size)
            ax.plot(truth["t"][kt], truth[name][kt], "k--", lw=0.6, label="truth")
        ax.set_ylabel(f"{name} [deg]")
        ax.legend(**LEGEND)
    axes[0].set_title("Attitude (roll + starboard down, pitch + bow up, heading from true north)")
    return fig


def plot_heave(sol: Columns, truth: Columns | None) -> Any:
    fig, axes = _axes(1, 3.5)
    ax, k = axes[0], _thin(sol["t"].size)
    ax.plot(sol["t"][k], sol["heave"][k], lw=0.8, label="real-time")
    has_delayed = "delayed_heave" in sol and bool(np.isfinite(sol["delayed_heave"]).any())
    if has_delayed:
        ax.plot(sol["delayed_t"][k], sol["delayed_heave"][k], lw=0.8, label="delayed (at delayed_t)")
    if truth is not None:
        kt = _thin(truth["t"].size)
        ax.plot(truth["t"][kt], truth["heave"][kt], "k--", lw=0.6, label="truth")
    ax.set_ylabel("heave [m] (+ down)")
    ax.set_title("Heave at the IMU: real-time and delayed" + ("" if has_delayed else
                 " (no delayed heave in this file: it starts after [heave] delayed_heave_delay_s)"))
    ax.legend(**LEGEND)
    return fig


def plot_track(sol: Columns, truth: Columns | None, delayed: Columns | None) -> Any:
    fig = _figure_class()(figsize=(8, 8), layout="constrained")
    ax = fig.subplots()
    ok = np.flatnonzero(np.isfinite(sol["lat"]) & np.isfinite(sol["lon"]))
    lat0, lon0 = (sol["lat"][ok[0]], sol["lon"][ok[0]]) if ok.size else (0.0, 0.0)
    for label, c, style in (("real-time", sol, "-"), ("delayed (smoother)", delayed, "."), ("truth", truth, "k--")):
        if c is not None:
            k = _thin(c["t"].size)
            e, n = local_en(c["lat"][k], c["lon"][k], lat0, lon0)
            ax.plot(e, n, style, lw=0.8, ms=2, label=label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"Track from the first fix ({lat0:.6f}, {lon0:.6f})")
    ax.legend(fontsize=8)
    return fig


def plot_sigmas(sol: Columns) -> Any:
    fig, axes = _axes(2, 2.8)
    k = _thin(sol["t"].size)
    for name in ("sigma_roll", "sigma_pitch", "sigma_heading"):
        if name in sol:
            axes[0].semilogy(sol["t"][k], sol[name][k], lw=0.8, label=name)
    if "sigma_horizontal" in sol:
        axes[1].semilogy(sol["t"][k], sol["sigma_horizontal"][k], lw=0.8, label="sigma_horizontal")
    axes[0].set_ylabel("1-sigma [deg]")
    axes[1].set_ylabel("1-sigma [m]")
    axes[0].set_title("Estimated standard deviations")
    for ax in axes:
        ax.legend(**LEGEND)
    return fig


def _runs(labels: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [start, end) of equal consecutive labels."""
    cuts = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.concatenate([[0], cuts])
    return list(zip(starts.tolist(), np.concatenate([cuts, [labels.size]]).tolist()))


def _colour(label: str, i: int) -> str:
    if label in STATE_COLOURS:
        return STATE_COLOURS[label]
    q = label.split(" ")[0]
    if q.isdigit() and int(q) in QUALITY_COLOURS:
        return QUALITY_COLOURS[int(q)]
    return f"C{i % 10}"


def plot_states(sol: Columns) -> Any:
    strips = state_strips(sol)
    t = sol["t"]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    edges = np.append(t, t[-1] + dt)
    fig = _figure_class()(figsize=(11, 1.6 + 0.55 * len(strips)), layout="constrained")
    ax = fig.subplots()
    seen: dict[str, Any] = {}
    for row, (name, labels) in enumerate(strips.items()):
        for i0, i1 in _runs(labels):
            lab = labels[i0] or "(empty)"
            c = _colour(labels[i0], len(seen))
            bar = ax.broken_barh([(edges[i0], edges[i1] - edges[i0])], (row - 0.4, 0.8), color=c)
            seen.setdefault(lab, bar)
    ax.set_yticks(range(len(strips)), list(strips))
    ax.invert_yaxis()
    ax.set_xlim(edges[0], edges[-1])
    ax.set_xlabel("t [s]")
    ax.set_title("Status, GGA quality and health over time")
    ax.legend(seen.values(), seen.keys(), **LEGEND)
    return fig


def plot_errors(sol: Columns, errors: Columns) -> Any:
    fig, axes = _axes(5)
    masks = score_masks(sol)
    k = _thin(sol["t"].size)
    for ax, q in zip(axes, ERROR_UNITS):
        r, m, n = rms_max(errors[q][masks[q]])
        ax.plot(sol["t"][k], errors[q][k], lw=0.7, color="0.7", label="all epochs")
        scored = np.where(masks[q], errors[q], np.nan)
        text = f"RMS {r:.4g}, max {m:.4g} {ERROR_UNITS[q]}" if n else "no epoch to score"
        ax.plot(sol["t"][k], scored[k], lw=0.8, label=f"scored: {text}")
        ax.set_ylabel(f"{q} [{ERROR_UNITS[q]}]")
        ax.legend(**LEGEND)
    axes[0].set_title("Errors against truth (solution minus truth; scored where NOMINAL, heave where settled)")
    return fig


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=100)
    return path


# ------------------------------------------------------------------ HTML


def _fmt(x: float | None, f: str = ".4g") -> str:
    return "–" if x is None or not math.isfinite(x) else format(x, f)


def _summary_rows(name: str, summary: dict[str, Any]) -> str:
    ttn = summary["time_to_nominal_s"]
    rows = [("solution", name), ("epochs", str(summary["epochs"])), ("duration", f"{summary['duration_s']:.1f} s"),
            ("time to NOMINAL", "not reached" if ttn is None else f"{ttn:.1f} s")]
    return "\n".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)


def _error_rows(summary: dict[str, Any]) -> str:
    out = []
    for q, e in summary.get("errors", {}).items():
        out.append(f'<tr id="err-{q}"><th>{q}</th><td>{ERROR_UNITS[q]}</td><td class="rms">{_fmt(e["rms"])}</td>'
                   f'<td class="max">{_fmt(e["max"])}</td><td>{e["epochs"]}</td></tr>')
    return "\n".join(out)


def _fraction_tables(summary: dict[str, Any]) -> str:
    parts = []
    for strip, fr in summary["fractions"].items():
        cells = "".join(f'<tr><td>{html.escape(k or "(empty)")}</td><td class="fraction">{100 * v:.1f} %</td></tr>'
                        for k, v in fr.items())
        parts.append(f'<table class="fractions" id="frac-{html.escape(strip)}"><tr><th colspan="2">'
                     f"{html.escape(strip)}</th></tr>{cells}</table>")
    return "\n".join(parts)


PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>seapath report: {name}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; max-width: 1150px; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 1.5em 1em 0; }}
th, td {{ border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; }}
td.rms, td.max, td.fraction {{ text-align: right; font-variant-numeric: tabular-nums; }}
table.fractions {{ display: inline-table; vertical-align: top; }}
img {{ max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }}
</style></head><body>
<h1>seapath report</h1>
<table>{summary}</table>
{errors}
<h2>Time per state (fraction of epochs)</h2>
{fractions}
<h2>Plots</h2>
{images}
</body></html>
"""


def render_html(name: str, summary: dict[str, Any], images: list[Path]) -> str:
    errors = ""
    if "errors" in summary:
        errors = ("<h2>Errors against truth</h2><p>Scored where the status is NOMINAL (heave where the heave "
                  "filter has settled).</p><table><tr><th>quantity</th><th>unit</th><th>RMS</th><th>max</th>"
                  f"<th>epochs</th></tr>{_error_rows(summary)}</table>")
    imgs = "\n".join(f'<figure><img src="{html.escape(p.name)}" alt="{html.escape(p.stem)}"></figure>' for p in images)
    return PAGE.format(name=html.escape(name), summary=_summary_rows(name, summary), errors=errors,
                       fractions=_fraction_tables(summary), images=imgs)


# ------------------------------------------------------------------ the report


def write_report(solution: str | Path, out_dir: str | Path, truth: str | Path | None = None) -> Report:
    """Read the solution (and truth, and the delayed file beside it); write the PNGs and ``index.html``."""
    _figure_class()                                  # fail before reading anything if matplotlib is missing
    solution, out = Path(solution), Path(out_dir)
    sol = read_csv(solution, SOLUTION_REQUIRED)
    tr = read_csv(truth, TRUTH_REQUIRED) if truth is not None else None
    delayed = read_delayed(solution)
    errors = errors_vs_truth(sol, tr) if tr is not None else None
    out.mkdir(parents=True, exist_ok=True)
    plots: list[tuple[str, Callable[[], Any]]] = [
        ("attitude.png", lambda: plot_attitude(sol, tr, delayed)), ("heave.png", lambda: plot_heave(sol, tr)),
        ("track.png", lambda: plot_track(sol, tr, delayed)), ("sigmas.png", lambda: plot_sigmas(sol)),
        ("states.png", lambda: plot_states(sol))]
    if errors is not None:
        plots.append(("errors.png", lambda: plot_errors(sol, errors)))
    rep = Report(out, [_save(make(), out / name) for name, make in plots], summary=summarise(sol, errors))
    rep.html = out / "index.html"
    rep.html.write_text(render_html(solution.name, rep.summary, rep.images), encoding="utf-8")
    return rep
