"""``seapath report``: plots, HTML summary and its numbers, bad input, and a real browser's view of the page."""
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from seapath import cli
from seapath.outputs.solution import read_solution
from seapath.service.replay import ReplayInputs, run_replay
from seapath.sim import dataset

mpimg = pytest.importorskip("matplotlib.image")

PNGS = ("attitude.png", "heave.png", "track.png", "sigmas.png", "states.png", "errors.png")
CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """200 s of simulated transit, replayed (all aiding), then ``seapath report`` as a user runs it."""
    d = tmp_path_factory.mktemp("report")
    info = dataset.write_dataset(d, "transit", 200.0, seed=1)
    rep = run_replay(ReplayInputs(str(info.files["imu.txt"]), nmea=str(info.files["nmea.txt"])),
                     d / "solution.csv", lever_arm_antenna=(-10.0, 2.0, -15.0), progress=False)
    r = subprocess.run([sys.executable, "-m", "seapath", "report", str(d / "solution.csv"), "--truth",
                        str(d / "truth.csv"), "--out", str(d / "out")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return {"dir": d, "out": d / "out", "replay": rep, "stdout": r.stdout}


def html_of(run) -> str:
    return (run["out"] / "index.html").read_text()


def test_every_plot_is_a_png_with_content(run):
    for name in PNGS:
        path = run["out"] / name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        img = mpimg.imread(path)
        assert img.ndim == 3 and img.shape[0] >= 200 and img.shape[1] >= 600, (name, img.shape)
        rgb = img[..., :3]
        assert rgb.std() > 0.05, name                                   # not a uniform image
        q = (rgb * 255).astype(np.uint32)
        assert np.unique(q[..., 0] << 16 | q[..., 1] << 8 | q[..., 2]).size > 50, name   # lines, text, fills
        assert str(path) in run["stdout"]


def test_the_page_embeds_every_png_by_relative_path(run):
    srcs = re.findall(r'<img src="([^"]+)"', html_of(run))
    assert sorted(srcs) == sorted(PNGS)
    assert sorted(p.name for p in run["out"].glob("*.png")) == sorted(PNGS)


def independent_errors(d: Path) -> dict[str, np.ndarray]:
    """Errors over NOMINAL epochs, computed here from the files (spherical earth for the position)."""
    s = read_solution(d / "solution.csv")
    tr = np.genfromtxt(d / "truth.csv", delimiter=",", names=True)
    assert np.allclose(s["t"], tr["t"])
    m = s["status"] == "NOMINAL"
    r = 6371e3
    dn = np.radians(s["lat"] - tr["lat"]) * r
    de = np.radians(s["lon"] - tr["lon"]) * r * np.cos(np.radians(tr["lat"]))
    return {"roll": (s["roll"] - tr["roll"])[m], "pitch": (s["pitch"] - tr["pitch"])[m],
            "heading": ((s["heading"] - tr["heading"] + 180.0) % 360.0 - 180.0)[m],
            "horizontal": np.hypot(dn, de)[m]}


def html_error(page: str, q: str) -> tuple[float, float]:
    m = re.search(rf'<tr id="err-{q}">.*?<td class="rms">([^<]+)</td><td class="max">([^<]+)</td>', page)
    assert m, q
    return float(m.group(1)), float(m.group(2))


def test_the_summary_numbers_agree_with_an_independent_computation(run):
    page = html_of(run)
    for q, e in independent_errors(run["dir"]).items():
        rms, mx = html_error(page, q)
        tol = 1e-2 if q == "horizontal" else 2e-3        # spherical earth here, WGS-84 in the report
        assert rms == pytest.approx(float(np.sqrt(np.mean(e**2))), rel=tol), q
        assert mx == pytest.approx(float(np.max(np.abs(e))), rel=tol), q
    assert 0.0 < html_error(page, "roll")[0] < 0.2
    s = read_solution(run["dir"] / "solution.csv")
    ttn = float(re.search(r"time to NOMINAL</th><td>([\d.]+) s", page).group(1))
    assert ttn == pytest.approx(run["replay"].alignment_time_s, abs=0.06)
    nominal = float(re.search(r"<td>NOMINAL</td><td class=\"fraction\">([\d.]+) %", page).group(1))
    assert nominal == pytest.approx(100 * np.mean(s["status"] == "NOMINAL"), abs=0.06)
    assert f"<td>{s['t'].size}</td>" in page


def write_csv(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    path.write_text(",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows))
    return path


HEADER = ["t", "lat", "lon", "h", "roll", "pitch", "heading", "heave", "sigma_roll", "sigma_pitch",
          "sigma_heading", "sigma_horizontal", "quality", "status", "health_gnss"]


def small_solution(path: Path, n: int = 400) -> Path:
    """A synthetic solution with empty fields and a ``health_gnss`` column (a future daemon's)."""
    rows = []
    for i in range(n):
        t = 100.0 + 0.05 * i
        status = "ALIGNING" if i < 100 else "NOMINAL"
        health = "ABSENT" if i < 50 else ("NOMINAL" if i < 300 else "DEGRADED")
        pos = ["", ""] if i < 60 else [f"{63.4 + 1e-6 * i:.9f}", f"{10.39 + 2e-6 * i:.9f}"]
        rows.append([f"{t:.2f}", *pos, "10.0", f"{math.sin(t):.4f}", f"{math.cos(t):.4f}", f"{(i * 0.9) % 360:.3f}",
                     f"{0.5 * math.sin(0.7 * t):.4f}", "0.02", "0.02", "0.1", "" if i < 60 else "0.8",
                     "0" if i < 60 else "1", status, health])
    return write_csv(path, HEADER, rows)


def test_health_columns_and_empty_fields(tmp_path):
    from seapath.tools.report import write_report
    rep = write_report(small_solution(tmp_path / "sol.csv"), tmp_path / "out")
    fr = rep.summary["fractions"]
    assert fr["health_gnss"] == pytest.approx({"NOMINAL": 0.625, "ABSENT": 0.125, "DEGRADED": 0.25})
    assert fr["status"] == {"NOMINAL": 0.75, "ALIGNING": 0.25} and "1 GPS" in fr["quality"]
    assert rep.summary["time_to_nominal_s"] == pytest.approx(5.0)
    assert "errors" not in rep.summary and not (tmp_path / "out" / "errors.png").exists()
    page = rep.html.read_text()
    assert 'id="frac-health_gnss"' in page and "errors against truth" not in page.lower()
    assert all(mpimg.imread(p)[..., :3].std() > 0.05 for p in rep.images)


@pytest.mark.parametrize("row, expected", [
    (["1.5", "63.4"], "sol.csv:3: expected 15 comma-separated fields, found 2"),
    (["1.5", "63.4", "x"] + [""] * 12, "sol.csv:3: column 'lon': expected a number or an empty field, found 'x'"),
    (["0.5"] + [""] * 12 + ["NOMINAL", ""], "sol.csv:3: column 't': expected times that increase"),
])
def test_bad_files_name_the_file_and_line(tmp_path, capsys, row, expected):
    good = ["1.0"] + [""] * 12 + ["NOMINAL", ""]
    path = write_csv(tmp_path / "sol.csv", HEADER, [good, row])
    assert cli.main(["report", str(path), "--out", str(tmp_path / "out")]) == 2
    assert expected in capsys.readouterr().err


def test_missing_columns_and_missing_files(tmp_path, capsys):
    path = write_csv(tmp_path / "sol.csv", ["t", "roll"], [["1.0", "0.1"]])
    assert cli.main(["report", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "sol.csv:1: expected columns lat, lon, pitch, heading, heave, status in the header" in capsys.readouterr().err
    assert cli.main(["report", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]) == 2
    assert "none.csv: cannot read" in capsys.readouterr().err


def test_without_matplotlib_the_error_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)             # import matplotlib -> ImportError
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    assert cli.main(["report", str(small_solution(tmp_path / "s.csv")), "--out", str(tmp_path / "o")]) == 2
    assert "pip install 'seapath[report]'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(not CHROMIUM.exists(), reason="no /usr/bin/chromium (.ci/run installs it)")
def test_a_headless_browser_lays_the_page_out(run, tmp_path):
    shot = tmp_path / "shot.png"
    r = subprocess.run([str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                        "--no-first-run", "--disable-background-networking", "--disable-component-update",
                        "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}",
                        "--window-size=1280,2000", (run["out"] / "index.html").as_uri()],
                       capture_output=True, text=True, timeout=90)
    assert r.returncode == 0 and shot.exists(), r.stderr[-2000:]
    img = mpimg.imread(shot)[..., :3]
    assert img.shape[:2] == (2000, 1280) and img.std() > 0.05
    inked = (img < 0.9).any(axis=2)                              # not white: text, tables, plot lines
    rows = inked.any(axis=1)
    assert rows[1000:].mean() > 0.5          # the lower half is filled by laid-out plots, not broken-image icons
    blue = (img[..., 2] > 0.5) & (img[..., 2] - img[..., 0] > 0.3)       # matplotlib's C0 lines, drawn
    assert blue[600:].sum() > 500
