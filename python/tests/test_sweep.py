"""``sqam sweep``: seeded runs are reproducible on the local pool, on Dask and alone; interrupted
sweeps resume without duplicating or losing runs; infeasible draws are recorded outcomes."""
from __future__ import annotations

import copy
import json
import math
import shlex

import numpy as np
import pytest

from sqam_tools import sweep
from sqam_tools.cli import main as cli_main

# A short T_d keeps each run to a few seconds; the draws are those of the real campaign.
QUICK = dict(duration=3.0, settle=0.5, check_every=50)
SEED0 = 7
N = 3


def _by_run(rows):
    return {r["run"]: r for r in rows}


def _assert_same_rows(a, b):
    a, b = _by_run(a), _by_run(b)
    assert sorted(a) == sorted(b)
    for k in a:
        assert sweep.rows_equal(a[k], b[k]), (k, sweep.format_row(a[k]), sweep.format_row(b[k]))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """N runs of lab on a 2-process spawn pool."""
    out = tmp_path_factory.mktemp("sweep_ref")
    doc = sweep.sweep("lab", N, out, seed0=SEED0, workers=2, **QUICK)
    rows = sweep.read_rows(out / "runs.csv")
    return out, doc, rows


def test_reference_sweep_writes_one_row_per_run_and_a_summary(reference):
    out, doc, rows = reference
    assert sorted(r["run"] for r in rows) == list(range(N))
    assert doc["runs"] == N
    assert (out / "histograms.png").stat().st_size > 0
    assert json.loads((out / "summary.json").read_text())["runs"] == N
    flown = [r for r in rows if r["outcome"] == "flown"]
    assert flown, [r["message"] for r in rows]
    from sqam_tools.config import load_config

    veh = load_config()["vehicle"]
    for r in flown:
        # margins are what they claim to be: distances of the extreme thrusts to the config's limits
        assert r["margin_low_N"] == pytest.approx(r["thrust_min_N"] - veh["thrust_min"], abs=1e-12)
        assert r["margin_high_N"] == pytest.approx(veh["thrust_max"] - r["thrust_max_N"], abs=1e-12)
        assert math.isfinite(r["min_h"]) and math.isfinite(r["min_distance_m"])
        assert r["thrust_ok"] == (r["margin_low_N"] >= -1e-9 and r["margin_high_N"] >= -1e-9)
        assert r["h_nonneg"] == (r["min_h"] >= 0)
        assert r["step_p50_ns"] <= r["step_p99_ns"] <= r["step_max_ns"]
        assert r["statuses"]
    # the worst-case entries point at real rows and carry a replay command with their index
    w = doc["worst"]["min_h"]
    assert w["value"] == min(r["min_h"] for r in flown)
    assert f"--only {w['run']}" in w["replay"] and f"--seed0 {SEED0}" in w["replay"]


def test_rows_differ_between_runs(reference):
    _, _, rows = reference
    params = {tuple(sweep.format_row(r)[2:2 + len(sweep.PARAM_COLUMNS)]) for r in rows}
    assert len(params) == N  # every run draws its own perturbation


def test_dask_local_cluster_gives_the_same_rows(reference, tmp_path):
    distributed = pytest.importorskip("distributed", reason="the 'sweep' extra (dask[distributed]) is not installed")
    _, _, ref = reference
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        sweep.sweep("lab", N, tmp_path, seed0=SEED0, scheduler=cl.scheduler_address, **QUICK)
    _assert_same_rows(sweep.read_rows(tmp_path / "runs.csv"), ref)


def test_interrupted_sweep_resumes_without_duplicates_or_losses(reference, tmp_path):
    _, _, ref = reference
    sweep.sweep("lab", 1, tmp_path, seed0=SEED0, workers=1, **QUICK)  # "interrupted" after 1 run
    with pytest.raises(ValueError, match="--resume"):
        sweep.sweep("lab", N, tmp_path, seed0=SEED0, workers=1, **QUICK)
    with pytest.raises(ValueError, match="seed0"):
        sweep.sweep("lab", N, tmp_path, seed0=SEED0 + 1, resume=True, workers=1, **QUICK)
    sweep.sweep("lab", N, tmp_path, seed0=SEED0, resume=True, workers=1, **QUICK)
    lines = (tmp_path / "runs.csv").read_text().splitlines()
    assert len(lines) == 1 + N
    _assert_same_rows(sweep.read_rows(tmp_path / "runs.csv"), ref)


def test_truncated_last_line_is_flown_again(reference, tmp_path):
    out, _, ref = reference
    text = (out / "runs.csv").read_text()
    assert text.endswith("\n")
    cut = text[: len(text) - 25]  # a kill in the middle of writing the last row
    (tmp_path / "runs.csv").write_text(cut)
    (tmp_path / "sweep.json").write_text((out / "sweep.json").read_text())
    last = int(cut.rsplit("\n", 1)[1].split(",", 1)[0])
    assert last not in _by_run(sweep.read_rows(tmp_path / "runs.csv"))
    sweep.sweep("lab", N, tmp_path, seed0=SEED0, resume=True, workers=1, **QUICK)
    lines = (tmp_path / "runs.csv").read_text().splitlines()
    assert len(lines) == 1 + N and all(len(ln.split(",")) >= len(sweep.COLUMNS) for ln in lines[1:])
    _assert_same_rows(sweep.read_rows(tmp_path / "runs.csv"), ref)


def test_a_row_equals_the_replay_of_its_run_by_the_printed_command(reference, tmp_path):
    _, doc, ref = reference
    k = N - 1
    cmd = doc["replay"].format(index=k)
    argv = shlex.split(cmd)
    assert argv[:2] == ["sqam", "sweep"]
    rc = cli_main(argv[1:] + ["--json", str(tmp_path / "row.json")])
    row = json.loads((tmp_path / "row.json").read_text())
    assert rc == (0 if row["outcome"] == "flown" and row["safe"] else 1)
    assert sweep.rows_equal(row, _by_run(ref)[k])


def test_infeasible_draws_are_recorded_outcomes_not_crashes(tmp_path):
    raw, ranges, _ = sweep.prepare("lab")
    ranges = copy.deepcopy(ranges)
    ranges["target"]["position_xy"] = 1.0  # targets inside obstacles, out of reach or out of the workspace
    ranges["obstacles"]["size_rel"] = 0.5
    rows = [sweep.run_one(j) for j in sweep.jobs_for(raw, ranges, 3, range(4), **QUICK)]
    bad = [r for r in rows if r["outcome"] != "flown"]
    assert bad, [r["outcome"] for r in rows]
    for r in bad:
        # refused: the pre-flight check found a passage the robust barrier cannot follow the plan through
        assert r["outcome"] in ("plan_failed", "invalid_scene", "refused") and r["message"] and r["success"] is False
        assert r["min_h"] is None  # nothing flown, nothing invented
    doc = sweep.summarize(rows)
    assert sum(doc["outcomes"].values()) == 4 and doc["success_rate"] <= 1 - len(bad) / 4


def test_draws_stay_inside_the_documented_ranges_and_depend_only_on_seed0_and_index():
    raw, ranges, _ = sweep.prepare("lab")
    for i in range(200):
        sc, p = sweep.perturb(raw, ranges, np.random.default_rng([11, i]))
        sc2, p2 = sweep.perturb(raw, ranges, np.random.default_rng([11, i]))
        assert sc == sc2 and p == p2
        for o, o0 in zip(sc["obstacles"], raw["obstacles"]):
            d = np.subtract(o["position"], o0["position"])
            assert np.all(np.abs(d[:2]) <= ranges["obstacles"]["position_xy"]) and d[2] == 0
            assert abs(o["yaw"] - o0.get("yaw", 0.0)) <= ranges["obstacles"]["yaw"]
            rel = np.divide(o["a"], o0["a"]) - 1
            assert np.all(np.abs(rel) <= ranges["obstacles"]["size_rel"] + 1e-12)
        assert np.all(np.abs(np.subtract(sc["start"][:3], raw["start"][:3]))
                      <= [ranges["start"]["position_xy"]] * 2 + [ranges["start"]["yaw"]])
        s = sc["simulation"]
        for key in ("mass_error", "inertia_error"):
            lo, hi = ranges["model"][key]
            assert lo <= s[key] <= hi
        lo, hi = ranges["wind"]["force"]
        assert lo - 1e-12 <= math.hypot(*s["wind"][:2]) <= hi + 1e-12 and s["wind"][2] == 0
        if "gust" in s:
            lo, hi = ranges["gust"]["peak"]
            assert lo - 1e-12 <= np.linalg.norm(s["gust"]["peak"]) <= hi + 1e-12
            assert ranges["gust"]["start"][0] <= s["gust"]["start"] <= ranges["gust"]["start"][1]
    a = sweep.perturb(raw, ranges, np.random.default_rng([11, 0]))[1]
    b = sweep.perturb(raw, ranges, np.random.default_rng([12, 0]))[1]
    assert a != b


@pytest.mark.parametrize("edit, where", [
    (lambda r: r["model"].pop("mass_error"), "model.mass_error is missing"),
    (lambda r: r["model"].update(mass_error=[0.2, 0.1]), "model.mass_error"),
    (lambda r: r["model"].update(mass_error=[-0.6, 0.1]), "model.mass_error"),
    (lambda r: r["wind"].update(force=float("nan")), "wind.force"),
    (lambda r: r["obstacles"].update(yaw=-0.1), "obstacles.yaw = -0.1"),
    (lambda r: r["noise"].update(position_std=[0.0, float("inf")]), "noise.position_std[1]"),
    (lambda r: r.update(extra={}), "extra is not a known section"),
    (lambda r: r["gust"].update(speed=1), "gust.speed is not a known key"),
    (lambda r: r["run"].update(settle="5"), "run.settle = '5'"),
    (lambda r: r["run"].update(success_tolerance=0.05), "run.success_tolerance is no longer used"),
])
def test_ranges_validation_names_the_field(edit, where):
    raw = yaml_ranges()
    edit(raw)
    with pytest.raises(ValueError) as e:
        sweep.load_ranges(raw)
    assert where in str(e.value)


def yaml_ranges():
    import yaml

    return yaml.safe_load(sweep.default_ranges_path("lab").read_text())


def test_summary_worst_cases_and_shares_from_synthetic_rows():
    base = {c: None for c in sweep.COLUMNS}

    def row(i, h, lo, hi, ok=True):
        r = dict(base, run=i, seed0=5, noise_seed=i + 100, outcome="flown", min_h=h, margin_low_N=lo,
                 margin_high_N=hi, min_distance_m=0.1, final_position_error_m=0.01, step_p50_ns=1.0,
                 step_p99_ns=2.0, step_max_ns=3.0, statuses="solved", plan_status="solved", wall_s=1.0,
                 h_nonneg=h >= 0, thrust_ok=lo >= 0 and hi >= 0, success=ok)
        return r

    rows = [row(0, 0.3, 1.0, 2.0), row(1, -0.01, 0.5, 2.0, False), row(2, 0.2, -0.1, 0.1, False),
            dict(base, run=3, seed0=5, outcome="plan_failed", message="no path", success=False, wall_s=0.1)]
    doc = sweep.summarize(rows, replay="sqam sweep lab --seed0 5 --only {index}")
    assert doc["worst"]["min_h"]["run"] == 1 and doc["worst"]["min_h"]["value"] == -0.01
    assert doc["worst"]["margin_low_N"]["run"] == 2 and doc["worst"]["margin_high_N"]["value"] == 0.1
    assert doc["worst"]["min_h"]["replay"] == "sqam sweep lab --seed0 5 --only 1"
    assert doc["share_h_nonneg_and_thrust_ok_of_flown"] == pytest.approx(1 / 3)
    assert doc["share_h_nonneg_and_thrust_ok_of_all"] == pytest.approx(1 / 4)
    assert doc["success_rate"] == pytest.approx(1 / 4)
    assert doc["outcomes"] == {"flown": 3, "plan_failed": 1}
    assert doc["not_flown"][0]["run"] == 3


def test_summary_counts_limit_touches_and_splits_generated_families():
    """Thrust-limit touches are counted from the row's own thrusts and margins (fraction of the
    range); a generated campaign's rows are grouped by family (the scene name without its seed)."""
    base = {c: None for c in sweep.COLUMNS}

    def row(i, scene, lo, hi, trk, h=1.0):  # T_min = 1, T_max = 15: range 14 N
        return dict(base, run=i, seed0=0, noise_seed=i, scene=scene, outcome="flown", min_h=h, min_distance_m=0.1,
                    thrust_min_N=1.0 + lo, thrust_max_N=15.0 - hi, margin_low_N=lo, margin_high_N=hi,
                    max_tracking_error_m=trk, final_position_error_m=0.0, step_p50_ns=1.0, step_p99_ns=1.0,
                    step_max_ns=1.0, statuses="solved", plan_status="solved", wall_s=1.0, h_nonneg=h >= 0,
                    thrust_ok=lo >= 0 and hi >= 0, success=True)

    rows = [row(0, "narrow_gap_7", 0.0, 3.0, 0.2), row(1, "forest_7", 2.0, 0.01, 0.05),
            row(2, "narrow_gap_8", 1.0, 3.0, 0.03), row(3, "stand_7", 2.0, 2.0, 0.01, h=-0.1)]
    doc = sweep.summarize(rows)
    assert doc["limit_touched_runs"] == 2  # 0 N and 0.01 N <= 0.1 % of 14 N; 1 N is not
    assert doc["limit_within_10pct_runs"] == 3  # 1 N < 1.4 N
    assert doc["worst"]["max_tracking_error_m"]["run"] == 0
    fam = doc["by_scene_family"]
    assert set(fam) == {"narrow_gap", "forest", "stand"}
    assert fam["narrow_gap"]["runs"] == 2 and fam["narrow_gap"]["limit_touched"] == 1
    assert fam["narrow_gap"]["max_tracking_error_m"] == 0.2 and fam["stand"]["h_nonneg_and_thrust_ok"] == 0
    assert "narrow_gap" in sweep.format_summary(doc)
    assert sweep.scene_family({"scene": "lab"}) == "lab"


def test_csv_round_trips_every_column_exactly():
    rng = np.random.default_rng(0)
    r = {c: float(rng.normal()) * 10.0 ** rng.integers(-12, 12) for c in sweep.COLUMNS}
    r.update(run=4, seed0=2, noise_seed=2**61 + 3, outcome="flown", message='a "quoted", comma; line',
             plan_status="solved", statuses="solved|solved_relaxed", plan_reached=True, success=False,
             safe=True, h_nonneg=False, thrust_ok=True, min_h=None)
    r.update({c: bool(k % 2) for k, c in enumerate(sorted(sweep.BOOL_COLUMNS - {"plan_reached", "success", "safe",
                                                                              "h_nonneg", "thrust_ok"}))})
    r["returned"] = None  # a mission without that check
    r.update({c: f"text of {c}" for c in sweep.STR_COLUMNS - {"outcome", "message", "plan_status", "statuses"}})
    import csv
    import io

    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(sweep.format_row(r))
    back = sweep.parse_row(next(csv.reader(io.StringIO(buf.getvalue()))))
    assert back == r


def test_cli_reports_bad_arguments_as_errors_not_tracebacks(tmp_path, capsys):
    assert cli_main(["sweep", "lab", "--runs", "0", "--out", str(tmp_path / "a")]) == 2
    assert "--runs = 0" in capsys.readouterr().err
    assert cli_main(["sweep", "tree", "--runs", "1", "--out", str(tmp_path / "b")]) == 2
    assert "no perturbation ranges for scenario 'tree'" in capsys.readouterr().err
    bad = tmp_path / "r.yaml"
    bad.write_text(sweep.default_ranges_path("lab").read_text().replace("mass_error: [-0.10, 0.10]",
                                                                         "mass_error: [0.10, -0.10]"))
    assert cli_main(["sweep", "lab", "--runs", "1", "--ranges", str(bad), "--out", str(tmp_path / "c")]) == 2
    assert "r.yaml: model.mass_error = [0.1, -0.1]" in capsys.readouterr().err
    assert cli_main(["sweep", "lab", "--only", "-1"]) == 2
    assert not (tmp_path / "c" / "runs.csv").exists()


def test_latency_is_drawn_reaches_the_plant_and_changes_the_flight():
    from sqam_tools.mission import plant_scenario
    from sqam_tools.scenario import load_scenario

    raw, ranges, _ = sweep.prepare("lab")
    lat = copy.deepcopy(ranges)
    lat["latency"]["measurement_delay"] = [0.02, 0.05]
    sc, p = sweep.perturb(raw, lat, np.random.default_rng([SEED0, 0]))
    assert 0.02 <= p["measurement_delay_s"] <= 0.05
    assert plant_scenario(load_scenario(sc))["measurement_delay"] == p["measurement_delay_s"]
    # the latency draw does not shift the other draws of the run
    sc0, p0 = sweep.perturb(raw, ranges, np.random.default_rng([SEED0, 0]))
    assert {k: v for k, v in p.items() if k != "measurement_delay_s"} == \
        {k: v for k, v in p0.items() if k != "measurement_delay_s"}
    assert "measurement_delay" not in sc0["simulation"]
    a = sweep.run_one(sweep.jobs_for(raw, lat, SEED0, [0], **QUICK)[0])
    b = sweep.run_one(sweep.jobs_for(raw, ranges, SEED0, [0], **QUICK)[0])
    assert a["outcome"] == b["outcome"] == "flown"
    assert a["measurement_delay_s"] == p["measurement_delay_s"] and b["measurement_delay_s"] == 0.0
    assert a["min_h"] != b["min_h"] and a["max_tracking_error_m"] != b["max_tracking_error_m"]


def test_scenario_measurement_delay_is_validated():
    from sqam_tools.scenario import load_scenario

    raw, _, _ = sweep.prepare("lab")
    for bad in (-0.01, float("nan"), "0.1", 2.0):
        d = copy.deepcopy(raw)
        d["simulation"]["measurement_delay"] = bad
        with pytest.raises(ValueError, match=r"simulation\.measurement_delay = "):
            load_scenario(d)
    d = copy.deepcopy(raw)
    d["simulation"]["measurement_delay"] = 0.01
    assert load_scenario(d).simulation.measurement_delay == 0.01


def test_breakdown_bins_partition_the_runs_and_count_the_safe_ones():
    rows = [{"gust_peak_N": g, "h_nonneg": g < 2.0, "thrust_ok": True} for g in np.linspace(0.0, 2.5, 41)]
    bins = sweep.breakdown(rows, "gust_peak_N", 4)
    assert sum(b["runs"] for b in bins) == len(rows)
    assert bins[0]["range"][0] == 0.0 and bins[-1]["range"][1] == 2.5
    safe = sum(round(b["share_safe"] * b["runs"]) for b in bins)
    assert safe == sum(r["h_nonneg"] for r in rows)
    assert bins[0]["share_safe"] == 1.0 and bins[-1]["share_safe"] < 1.0


def test_summarize_reads_an_older_csv_without_flying_and_resume_refuses_it(reference, tmp_path):
    out, _, ref = reference
    import csv

    new_cols = ("ring_passed", "returned", "task_completed")
    with open(out / "runs.csv", newline="") as fh:
        table = list(csv.reader(fh))
    keep = [i for i, c in enumerate(table[0]) if c not in new_cols]
    with open(tmp_path / "runs.csv", "w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows([[r[i] for i in keep] for r in table])
    (tmp_path / "sweep.json").write_text((out / "sweep.json").read_text())
    doc = sweep.summarize_dir(tmp_path)
    assert doc["runs"] == N and doc["complete_prefix"] == N
    rows = _by_run(sweep.read_rows(tmp_path / "runs.csv", strict=False))
    for k, r in _by_run(ref).items():
        assert all(rows[k][c] is None for c in new_cols)
        assert sweep.rows_equal(rows[k], r, ignore=sweep.TIMING_COLUMNS + new_cols)
    assert json.loads((tmp_path / "summary.json").read_text())["worst"]["min_h"]["replay"].endswith(
        f"--only {doc['worst']['min_h']['run']}")
    with pytest.raises(ValueError, match="header does not match"):
        sweep.sweep("lab", N + 1, tmp_path, seed0=SEED0, resume=True, workers=1, **QUICK)


def test_generated_campaign_runs_are_the_generated_scenes_with_drawn_disturbances():
    """``sqam sweep generated[:KIND,...]``: run i is scene KINDS[i % k] with seed seed0 + i // k
    (unjittered: the bundled generated.yaml's scene widths are 0), disturbed by the ranges' draws;
    the same job gives the same scenario; an unknown family is an error naming it."""
    from sqam_tools import scenes

    raw, ranges, name = sweep.prepare("generated:narrow_gap,stand")
    assert name == "generated" and raw == {"generated": ["narrow_gap", "stand"]}
    assert ranges["gust"]["peak"][1] <= 2.0 and ranges["latency"]["measurement_delay"][1] == pytest.approx(0.01)
    seen = set()
    for i in range(4):
        job = sweep.jobs_for(raw, ranges, 11, [i])[0]
        sc, p = sweep.job_scenario(job)
        kind, seed = ("narrow_gap", "stand")[i % 2], 11 + i // 2
        ref = scenes.generate_dict(kind, seed)
        assert p["scene"] == ref["name"] == f"{kind}_{seed}"
        assert [o["position"] for o in sc["obstacles"]] == [o["position"] for o in ref["obstacles"]]
        assert [o["a"] for o in sc["obstacles"]] == [o["a"] for o in ref["obstacles"]]
        assert sc["target"] == ref["target"]
        sim = sc["simulation"]
        assert 0.0 <= p["gust_peak_N"] <= 2.0 and 0.0 <= p["wind_N"] <= 0.5
        assert 0.0 <= sim["measurement_delay"] <= 0.01 if "measurement_delay" in sim else p["measurement_delay_s"] == 0
        assert sweep.job_scenario(job) == (sc, p)
        seen.add(p["noise_seed"])
    assert len(seen) == 4  # each run its own stream
    with pytest.raises(ValueError, match="'pillars' is not a scene family"):
        sweep.prepare("generated:pillars")


def test_generated_campaign_row_names_its_scene_and_flies(tmp_path):
    """One run of a generated campaign, replayed by its printed command's arguments: flown, with
    the scene in the row and the row's figures finite."""
    row = sweep.replay("generated:stand", 0, seed0=5, check_every=50)
    assert row["scene"] == "stand_5", row
    assert row["outcome"] == "flown", row["message"]
    assert math.isfinite(row["min_h"]) and math.isfinite(row["max_tracking_error_m"])
    cmd = sweep.replay_command("generated:stand", 5, check_every=50)
    assert cmd.startswith("sqam sweep generated:stand --seed0 5")
