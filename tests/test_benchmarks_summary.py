"""``python -m benchmarks``: the Markdown summary built from (small, fake) benchmark JSON files."""
import json
import math

import pytest

import benchmarks.__main__ as suite


def write(d, name, doc):
    (d / name).write_text(json.dumps(doc))


@pytest.fixture
def results(tmp_path):
    write(tmp_path, "mru.json", {
        "args": {"seeds": 3, "duration": 600.0, "settle": 120.0},
        "cases": [{"case": "transit, heading + speed log", "scenario": "transit", "aiding": ["heading", "speedlog"],
                   "worst_over_seeds": {"roll_rms": 0.0502, "roll_max": 0.1239, "pitch_rms": 0.0418,
                                        "pitch_max": 0.141, "heading_rms": 0.798, "heading_max": 1.5,
                                        "heave_rms_m": 0.0312, "heave_max_m": 0.0957,
                                        "horizontal_rms_m": math.nan, "horizontal_max_m": math.nan}},
                  {"case": "circle, heading, NO speed log", "scenario": "circle", "aiding": ["heading"],
                   "worst_over_seeds": {"roll_rms": 0.98, "pitch_rms": 1.17}}],
        "core_cost": {"us_per_sample": 25.5, "realtime_factor_at_200hz": 195.7}, "processor_us_per_sample": 63.5})
    write(tmp_path, "smoother.json", {
        "args": {"duration": 600.0, "settle": 120.0, "seed": 1},
        "cases": {"transit, GNSS + HDT": {"roll_rms": 0.0256, "roll_max": 0.0554, "pitch_rms": 0.0117,
                                          "pitch_max": 0.0354, "heading_rms": 0.0091, "heading_max": 0.03,
                                          "horizontal_rms_m": 0.441, "horizontal_max_m": 1.23,
                                          "update_ms_median": 0.779, "update_ms_p99": 3.31, "update_ms_max": 7.7,
                                          "processor_realtime_factor": 44.4}},
        "outage": {"roll_rms": 0.0245, "horizontal_rms_m": 0.55},
        "replay": {"replay_realtime_factor": 37.9, "wall_s": 15.8, "duration_s": 600.0,
                   "cli_wall_s": 18.0, "cli_realtime_factor": 33.3}})
    write(tmp_path, "heave.json", {
        "args": {"seeds": 2, "duration": 1800.0, "settle": 900.0},
        "cases": [{"case": "rough Hs 3 Tp 9", "mode": "auto", "seed": s, "heave_rms_m": 0.61, "rt_err_m": e,
                   "rt_err_max_m": 0.07, "delayed_err_m": 0.0054, "delayed_err_max_m": 0.02,
                   "rt_point_err_m": 0.0223, "delayed_point_err_m": 0.0154} for s, e in ((1, 0.012), (2, 0.018))]})
    write(tmp_path, "zenoh.json", {"rate_hz": {"attitude": 200.0}, "latency_ms": {"median": 26.0, "p99": 46.6,
                                                                                  "max": 51.0},
                                   "liveliness_loss_s": 0.016})
    write(tmp_path, "latency.json", {"telegrams": {"psxn23": {"p50_ms": 1.5, "p99_ms": 4.25, "max_ms": 9.0}}})
    write(tmp_path, "runs.json", {
        "mru": {"name": "mru", "args": [], "returncode": 0, "wall_s": 193.0, "max_rss_mib": 210.0,
                "finished_unix": 0.0},
        "heave": {"name": "heave", "args": ["--duration", "600"], "returncode": 1, "wall_s": 12.0,
                  "max_rss_mib": 180.0, "finished_unix": 0.0}})
    return tmp_path


def rows_of(text, first_cell):
    return [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines()
            if line.startswith(f"| {first_cell} ")]


def test_accuracy_rows_per_scenario_and_aiding(results):
    text = suite.write_summary(results)
    assert (results / "SUMMARY.md").read_text() == text
    transit = {r[1]: r for r in rows_of(text, "transit")}
    assert transit["heading + speed log"][2:8] == ["0.050 / 0.124", "0.042 / 0.141", "0.798 / 1.500",
                                                 "3.1 / 9.6", "–", "mru"]
    assert transit["GNSS + HDT"][2:8] == ["0.026 / 0.055", "0.012 / 0.035", "0.009 / 0.030", "–",
                                          "0.44 / 1.23", "smoother"]
    assert transit["GNSS + HDT, 60 s GNSS outage"][2] == "0.025 / –"
    assert rows_of(text, "circle")[0][1:4] == ["heading, NO speed log", "0.980 / –", "1.170 / –"]
    assert "`mru`: 600 s per case, scored after 120 s, worst of 3 seeds" in text


def test_heave_worst_over_seeds(results):
    (row,) = rows_of(suite.build_summary(results), "rough Hs 3 Tp 9")
    assert row == ["rough Hs 3 Tp 9", "auto", "61.0", "1.80 / 7.00", "0.54 / 2.00", "2.23", "1.54"]


def test_performance_latency_memory_and_failures(results):
    text = suite.build_summary(results)
    perf = {r[0]: r[1] for r in (line.strip("|").split("|") for line in text.splitlines()
                                 if line.startswith("| ")) for r in [[c.strip() for c in r]]}
    assert perf["MRU core per sample"].startswith("25.5 µs (196x real time at 200 Hz)")
    assert perf["smoother update, transit, GNSS + HDT"].startswith("median 0.78 ms, p99 3.31 ms, max 7.7 ms")
    assert perf["replay real-time factor"].startswith("38x for 600 s at 200 Hz")
    assert "`seapath replay` command 33x" in perf["replay real-time factor"]
    assert perf["service latency, telegrams.psxn23"] == "p50 1.5 ms, p99 4.2 ms, max 9.0 ms"
    assert perf["zenoh, sample time to subscriber"].startswith("p50 26.0 ms, p99 46.6 ms, max 51.0 ms")
    assert perf["peak memory, `benchmarks.mru`"] == "210 MiB RSS"
    assert "**Failed:** heave" in text and "**FAILED** (exit 1)" in perf["`python -m benchmarks.heave --duration 600`"]


def test_missing_and_broken_files_leave_gaps_not_errors(tmp_path):
    (tmp_path / "mru.json").write_text("{ not json")
    text = suite.build_summary(tmp_path)
    assert text.startswith("# Benchmark summary") and "## Accuracy" not in text


def test_a_failing_module_is_recorded_and_the_suite_goes_on(tmp_path, monkeypatch, capsys):
    ran = []

    def fake(name, args):
        ran.append(name)
        return suite.ModuleRun(name, args, 3 if name == "mru" else 0, 1.0, 50.0, 0.0)

    monkeypatch.setattr(suite, "run_module", fake)
    assert suite.main(["--only", "mru,fuzz_decoders", "--results", str(tmp_path)]) == 1
    assert ran == ["mru", "fuzz_decoders"]
    runs = json.loads((tmp_path / "runs.json").read_text())
    assert runs["mru"]["returncode"] == 3 and runs["fuzz_decoders"]["returncode"] == 0
    assert "**Failed:** mru" in (tmp_path / "SUMMARY.md").read_text()
    assert suite.main(["--summary-only", "--results", str(tmp_path)]) == 0
    with pytest.raises(SystemExit):
        suite.main(["--only", "nonesuch"])
    assert "expected a comma-separated list" in capsys.readouterr().err


def test_quick_flags_are_short():
    assert suite.module_args("mru", quick=False) == []
    assert "--seeds" in suite.module_args("mru", quick=True)
    assert suite.module_args("fuzz_decoders", quick=True) == ["--count", "20000"]


def test_the_readme_block_between_the_markers_is_replaced(tmp_path) -> None:
    from benchmarks.__main__ import update_readme
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\nbefore\n<!-- SUMMARY -->\nold table\n<!-- /SUMMARY -->\nafter\n")
    assert update_readme("# Benchmark summary\n\n## Accuracy\n\n| a |\n|---|\n| 1 |\n", readme)
    text = readme.read_text()
    assert "old table" not in text and "#### Accuracy" in text and "| 1 |" in text
    assert text.startswith("# x\n\nbefore\n<!-- SUMMARY -->\n### Summary") and text.endswith("<!-- /SUMMARY -->\nafter\n")
    assert not update_readme("# t\n", tmp_path / "none.md")
