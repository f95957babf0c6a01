"""The ``sqam`` command line.

Sub-commands grow with the project; each prints a short summary and writes its artefacts.

    sqam demo [--out DIR]     geometry demo: SQ shapes, closest points, critical proxies
    sqam plan SCENARIO [--json OUT.json] [--npz OUT.npz] [--plot OUT.png]
                   [--timing feasible|paper] [--variant default|paper] [--html [OUT.html]]
                              whole-body plan (Voronoi + equilibrium manifold), Table-1 metrics,
                              the approach's timing (speed profile in the plot)
    sqam run SCENARIO [--out DIR] [--json OUT.json] [--animate] [--html] [--mcap] [--ablate hocbf,dob]
                   [--variant default|paper]
                              the mission (sec. 6): take off, deploy, follow the plan on the
                              safety-critical closed loop, pass the ring, grasp, return
    sqam bench SCENARIO [...] [--generated N --seed S] [--seeds N] [--json OUT.json] [--plot OUT.png] [--methods ...]
                              the paper's benchmark (Table 1, Fig. 5): proposed, ellipse ablation,
                              RRT* (OMPL), MPPI on each scenario, and on N held-out generated scenes
    sqam fidelity [--generated N --seed S] [--scenes ...] [--revert KEYS] [--json F] [--md F] [--workers K]
                              every deviation of the default from the paper, measured (docs/fidelity.md)
    sqam faults [--json OUT.json] [--quick] [--kinds rotor,delay,...]
                              fault survival: the closed loop under rotor loss, measurement
                              delay and dropout, stuck servos, late obstacles (docs/faults.md)
    sqam sweep SCENARIO --runs N [--seed0 S] [--workers K | --scheduler ADDRESS] [--out DIR] [--resume]
                              Monte-Carlo safety campaign (perturbed scenes, mismatch, wind, gusts,
                              noise); --only INDEX replays one run of it; --summarize [--html]
                              re-summarizes (summary.html: histograms + the worst runs' 3D replays)
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import __version__


def _demo(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .geometry import Superquadric, closest_points, critical_proxy, pose2

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    # Left: the exponent family (eq. 3 in 2D).
    t = np.linspace(-np.pi, np.pi, 721)
    for k, eps in enumerate([0.1, 0.3, 0.6, 1.0, 1.5, 2.0]):
        s = Superquadric([1.0, 0.6], [eps])
        p = s.surface_radial(np.c_[np.cos(t), np.sin(t)])
        axes[0].plot(p[:, 0], p[:, 1], label=f"eps = {eps}")
    axes[0].set_aspect("equal")
    axes[0].set_title("2D superquadrics, a = (1.0, 0.6)")
    axes[0].legend(fontsize=8)
    # Right: a scene of obstacle SQs, a robot link, closest points and critical proxies.
    link = Superquadric([0.175, 0.02], [0.2])
    link_pose = pose2(0.0, 0.0, 0.4)
    scene = {
        "cuboid 0.40 x 0.31": (Superquadric([0.2, 0.155], [0.1]), pose2(0.55, 0.35, 0.2)),
        "cuboid 0.48 x 0.39": (Superquadric([0.24, 0.195], [0.1]), pose2(-0.5, 0.45, -0.3)),
        "cylinder r 0.29": (Superquadric([0.29, 0.29], [1.0]), pose2(0.3, -0.6, 0.0)),
    }
    summary = {"version": __version__, "pairs": []}

    def draw(sqo, pose, **kw):
        p = sqo.surface_radial(np.c_[np.cos(t), np.sin(t)], pose)
        axes[1].plot(p[:, 0], p[:, 1], **kw)

    draw(link, link_pose, color="tab:blue", lw=2, label="robot link SQ")
    for name, (obs, pose) in scene.items():
        draw(obs, pose, color="k")
        cp = closest_points(link, link_pose, obs, pose)
        px = critical_proxy(link, link_pose, obs, pose)
        axes[1].plot(*np.c_[cp.point_a, cp.point_b], "r--", lw=1)
        axes[1].plot(*px.point, "mo", ms=5)
        summary["pairs"].append(
            {"obstacle": name, "status": str(cp.status), "distance_m": cp.distance, "proxy_h": px.h, "proxy_point": px.point.tolist()}
        )
    axes[1].plot([], [], "r--", label="closest points")
    axes[1].plot([], [], "mo", label="critical proxy (min h_obstacle)")
    axes[1].set_aspect("equal")
    axes[1].legend(fontsize=8, loc="lower left")
    axes[1].set_title("Closest points and critical proxies")
    fig.tight_layout()
    fig.savefig(out / "geometry_demo.png", dpi=120)
    (out / "geometry_demo.json").write_text(json.dumps(summary, indent=2))
    for p in summary["pairs"]:
        print(f"  {p['obstacle']:<20} {p['status']:<12} distance {p['distance_m']:.4f} m   proxy h {p['proxy_h']:.4f}")
    print(f"wrote {out / 'geometry_demo.png'} and {out / 'geometry_demo.json'}")
    return 0


def _planner_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--planner", choices=("2d", "3d", "auto"), default=None,
                   help="2d: the planar planner; 3d: the 3D whole-body planner (height and the pitch joint, layered "
                        "route with a reach edge); auto: 3D unless the scene is prismatic (default: the scenario's "
                        "planner key, itself 2d by default; docs/planner.md)")


def _plan(args: argparse.Namespace) -> int:
    from . import metrics
    from .planner import plan
    from .timing import plan_timing

    p = plan(args.scenario, variant=args.variant, planner=args.planner)
    m = p.metrics
    timed = plan_timing(p, args.timing if args.timing or args.variant == "default" else "paper")
    c = timed["check"]
    print(f"sqam plan {p.scenario.name}{'' if args.variant == 'default' else ' (variant ' + args.variant + ')'}: "
          f"{len(p.s)} samples, status {p.info['status']}, reached {m['reached']} "
          f"(position error {m['final_position_error_m']:.4f} m, heading error {m['final_heading_error_rad']:.4f} rad)")
    print(f"  planning time {1e3 * m['planning_time_s']:.2f} ms (global {1e3 * p.timing['global_s']:.2f}, local "
          f"{1e3 * p.timing['local_s']:.2f}, checks {1e3 * p.timing['checks_s']:.2f})")
    print(f"  min distance {m['min_distance_m']:.4f} m, arc length {m['arc_length_m']:.3f} m, jerkiness {m['jerkiness']:.4g}")
    print(f"  timing {timed['timing']}: approach {timed['duration_s']:.2f} s, timed in {1e3 * timed['timing_wall_s']:.2f} ms "
          f"(planning {1e3 * m['planning_time_s']:.2f} ms); peak base speed {c['base_speed']:.3f} m/s, yaw rate "
          f"{c['yaw_rate']:.3f} rad/s, joint speed {max(c['joint_speed']):.3f} rad/s, thrusts "
          f"[{c['thrust_min']:.2f}, {c['thrust_max']:.2f}] N (margin {c['thrust_margin']:.2f} N)")
    if p.planner == "3d":
        ri = p.info["route_info"]
        print(f"  3D planner: route '{ri['kind']}' in the layer at {ri['layer_altitude_m']:.3f} m (layers tried "
              f"{[round(h, 3) for h in p.info['layers_m']]}), height [{p.height.min():.3f}, {p.height.max():.3f}] m, "
              f"|theta2| <= {np.abs(p.theta2).max():.3f} rad, end-effector height {p.eef_height[-1]:.3f} m")
    lo, hi = p.info["flight_band_m"]
    unions = [" + ".join(g) for g in p.info["groups"] if len(g) > 1]
    print(f"  flight band [{lo:.3f}, {hi:.3f}] m: {len(p.info['obstacles_in_plane'])} obstacles in the plane"
          f"{' (unions: ' + '; '.join(unions) + ')' if unions else ''}, out of it: "
          f"{', '.join(p.info['obstacles_out_of_plane']) or 'none'}")
    if args.json:
        doc = {k: m[k] for k in ("planning_time_s", "min_distance_m", "arc_length_m", "jerkiness", "reached")}
        doc.update({"scenario": p.scenario.name, "variant": args.variant, "backend": "cpp",  # the C++ local planner (the numpy one is the tests' oracle)
                    "definitions": metrics.DEFINITIONS,
                    "details": {k: v for k, v in m.items() if k not in doc}, "timing": p.timing,
                    "info": {k: (v if isinstance(v, (int, float, str, bool)) else str(v)) for k, v in p.info.items()},
                    "trajectory_timing": {"timing": timed["timing"], "approach_duration_s": timed["duration_s"],
                                          "timing_wall_s": timed["timing_wall_s"], "check": timed["check"]}})
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(doc, indent=2))
        print(f"  wrote {args.json}")
    if args.npz:
        Path(args.npz).parent.mkdir(parents=True, exist_ok=True)
        np.savez(args.npz, s=p.s, z_sys=p.z_sys, eef=p.eef, u=p.u, body_poses=p.body_poses, body_shapes=p.body_shapes,
                 obstacle_poses=p.obstacle_poses, obstacle_shapes=p.obstacle_shapes)
        print(f"  wrote {args.npz}")
    if args.plot:
        from .planner.figure import plot_plan

        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        plot_plan(p, args.plot, timed=timed)
        print(f"  wrote {args.plot}")
    if args.html:
        from .replay import write_plan_replay

        print(f"  wrote {write_plan_replay(p, args.html)}")
    return 0


def _ablations(text: str | None) -> tuple:
    if text is None or text.strip() in ("", "none"):
        return ()
    out = tuple(w.strip() for w in text.split(",") if w.strip())
    for w in out:
        if w not in ("hocbf", "dob"):
            raise ValueError(f"--ablate: unknown ablation {w!r} (expected hocbf, dob, a comma list of them, or none)")
    return out


def print_run_summary(s, files: dict | None = None) -> None:
    """The one-screen summary of a mission (`s`: its mission.MissionSummary)."""
    print(f"sqam run {s.scenario}{'' if s.variant == 'default' else ' (variant ' + s.variant + ')'}: "
          f"{'SAFE' if s.safe else 'NOT SAFE'}, task {'completed' if s.task_completed else 'NOT completed'}")
    print("  phases  " + "  ".join(f"{p['name']} {p['t0']:.0f}-{p['t1']:.0f}" for p in s.phases) + " s")
    print(f"  min h_co {s.min_h:.3f}   thrusts [{s.thrust_min_N:.2f}, {s.thrust_max_N:.2f}] N "
          f"(limits {list(s.thrust_limits_N)})")
    w = s.min_distance_where
    print(f"  min robot-obstacle distance {s.min_distance_m:.4f} m (independent 3D check; {w.robot_sq} - "
          f"{w.obstacle} at t = {w.t:.1f} s)")
    if s.control_lost_at_s is not None:
        print(f"  CONTROL LOST at t = {s.control_lost_at_s:.1f} s (position error > 1 m or tilt > 1 rad)")
    if s.ring_passed is not None:
        print(f"  ring passed {s.ring_passed} (closest disc crossing {100 * s.ring_min_radial_m:.1f} cm from the "
              f"centre, radius {100 * s.ring_radius_m:.0f} cm)")
    print(f"  returned {s.returned} (final position error {100 * s.return_error_m:.2f} cm, tolerance "
          f"{100 * s.return_tolerance_m:.0f} cm)   max tracking error {s.max_tracking_error_m:.3f} m "
          f"(rms {s.rms_tracking_error_m:.3f})")
    c = s.controller_step_ns
    print(f"  controller step p50 {c.p50 / 1e3:.1f} us  p99 {c.p99 / 1e3:.1f} us   statuses {list(s.statuses_seen)}"
          + (f"  ({s.fallback_steps} steps on the thrust-only fallback)" if s.fallback_steps else ""))
    print(f"  planning {s.planning_time_s * 1e3:.1f} ms, {s.simulated_s:.0f} s simulated in "
          f"{s.simulation_wall_s:.2f} s")
    for v in (files or {}).values():
        print(f"  wrote {v}")


def print_ablation_table(table: dict) -> None:
    print(f"  {'variant':<10} {'min h':>7} {'min dist [m]':>12} {'max err [m]':>11} {'thrusts [N]':>13}  ring  home  safe"
          "  lost control at")
    for name, r in table.items():
        lost = "-" if r["control_lost_at_s"] is None else f"{r['control_lost_at_s']:.1f} s"
        print(f"  {name:<10} {r['min_h']:7.3f} {r['min_distance_m']:12.4f} {r['max_tracking_error_m']:11.3f} "
              f"{r['thrust_min_N']:6.2f}-{r['thrust_max_N']:<6.2f}  {str(r['ring_passed'])[0]:>4}  "
              f"{str(r['returned'])[0]:>4}  {str(r['safe'])[0]:>4}  {lost}")


def _run(args: argparse.Namespace) -> int:
    from .mission import ablate, run, save, save_ablation

    which = _ablations(args.ablate)
    say = (lambda m: print("  " + m, flush=True))
    disturbance = {}
    if args.gust_start is not None:
        disturbance["gust_start"] = args.gust_start
    if args.gust_duration is not None:
        disturbance["gust_duration"] = args.gust_duration
    res = run(args.scenario, settle=args.settle, seed=args.seed, progress=say, disturbance=disturbance or None,
              timing=args.timing, mission={"dob_start": args.dob_start} if args.dob_start else None, variant=args.variant,
              planner=args.planner)
    files = save(res, args.out, animate=args.animate, progress=say)
    if args.html:
        from .replay import write_run_replay

        files["replay"] = str(write_run_replay(res, args.out))
    if args.mcap:
        from .export import write_run_mcap

        files["mcap"] = str(write_run_mcap(res, args.out))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res.summary.to_dict(), indent=2))
        files["json_copy"] = args.json
    ab = None
    if which:
        ab = ablate(res.scenario, which, base=res, settle=args.settle, seed=args.seed, progress=say)
        files.update(save_ablation(ab, args.out))
    print_run_summary(res.summary, files)
    if ab is not None:
        print("ablations (same seed, gust, wind, mismatch and noise):")
        print_ablation_table(ab["table"])
    return 0 if res.summary.safe else 1


def _bench(args: argparse.Namespace) -> int:
    from .baselines import bench

    methods = tuple(args.methods.split(",")) if args.methods else bench.METHODS
    for m in methods:
        if m not in bench.METHODS:
            raise ValueError(f"--methods: unknown method {m!r} (known: {', '.join(bench.METHODS)})")
    rrt = {"budget_s": args.rrt_budget if args.rrt_budget is not None else (None if args.rrt_iterations else 10.0)}
    if args.rrt_iterations:
        rrt["max_iterations"] = args.rrt_iterations
    rrt["motion_validator"] = args.rrt_motion_validator
    options = {"rrt_star": rrt, "mppi": {"max_steps": args.mppi_steps}}
    progress = None if args.quiet else bench.default_progress
    scenarios = list(args.scenarios)
    if args.generated:
        from .scenes import KINDS
        from .sweep import generated_scene

        kinds = tuple(args.kinds.split(",")) if args.kinds else KINDS
        for k in kinds:
            if k not in KINDS:
                raise ValueError(f"--kinds: unknown family {k!r} (known: {', '.join(KINDS)})")
        scenarios += [generated_scene(kinds, args.seed, i) for i in range(args.generated)]
    if not scenarios:
        raise ValueError("sqam bench: give scenarios, or --generated N")
    docs = []
    for sc in scenarios:
        doc = bench.bench_scenario(sc, args.seeds, methods, options, progress, keep_results=bool(args.plot))
        docs.append(doc)
        if not args.generated or not args.quiet:
            print(bench.format_table(doc))
            print()
    held = bench.held_out_summary(docs[len(args.scenarios):]) if args.generated else None
    if held:
        print(bench.format_held_out(held))
    if args.json:
        out = {"definitions": {**bench.metrics.DEFINITIONS, "success": "reached and min_distance_m > 0",
                               "time_to_first_s": "RRT*: wall clock to its first exact solution [s]",
                               "time_to_within_10pct_s": "RRT*: wall clock until its best path cost is within 10 % of its cost at the end of the run (the budget) [s]",
                               "time_to_within_1pct_s": "RRT*: the same within 1 % [s]",
                               "speed_ratios": "per scenario: median time of RRT* (to the budget, first solution, within 10 % / 1 %) and MPPI over the proposed planner's median planning time"},
               "paper_table1": {m: dict(zip(bench.METRICS, v)) for m, v in bench.PAPER.items()},
               "seeds": args.seeds, "options": options,
               "generated": ({"scenes": args.generated, "seed": args.seed, "kinds": args.kinds or "all",
                              "held_out": held} if held else None),
               "scenarios": [{k: v for k, v in d.items() if not k.startswith("_")} for d in docs]}
        if len(docs) == 1:
            out["methods"] = out["scenarios"][0]["methods"]
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"wrote {args.json}")
    if args.plot:
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        bench.plot(docs, args.plot)
        print(f"wrote {args.plot}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from . import sweep

    if args.only is not None:
        if args.only < 0:
            raise ValueError(f"--only = {args.only} must be a run index >= 0")
        row = sweep.replay(args.scenario, args.only, seed0=args.seed0, ranges=args.ranges, duration=args.duration,
                           settle=args.settle, check_every=args.check_every, timing=args.timing,
                           variant=args.variant)
        print(json.dumps(row, indent=1))
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(row, indent=1))
        return 0 if row["outcome"] == "flown" and row["safe"] else 1
    if args.summarize:
        doc = sweep.summarize_dir(args.out, args.runs)
        print(sweep.format_summary(doc))
        print(f"runs 0..{doc['complete_prefix'] - 1} all present; wrote {Path(args.out) / 'summary.json'}, "
              f"{Path(args.out) / 'histograms.png'}")
        if args.html:
            from .replay_sweep import write_summary_html

            print(f"wrote {write_summary_html(args.out, doc, progress=None if args.quiet else print)}")
        return 0
    if args.runs is None:
        raise ValueError("--runs is required (or --only INDEX to replay one run)")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers = {args.workers} must be >= 1")
    progress = None if args.quiet else (lambda m: print(m, flush=True))
    doc = sweep.sweep(args.scenario, args.runs, args.out, seed0=args.seed0, ranges=args.ranges, workers=args.workers,
                      scheduler=args.scheduler, resume=args.resume, duration=args.duration, settle=args.settle,
                      check_every=args.check_every, progress=progress, timing=args.timing, variant=args.variant)
    print(sweep.format_summary(doc))
    print(f"wrote {Path(args.out) / 'runs.csv'}, {Path(args.out) / 'summary.json'}, {Path(args.out) / 'histograms.png'}")
    return 0


def _faults(args: argparse.Namespace) -> int:
    from . import faults

    kinds = tuple(args.kinds.split(",")) if args.kinds else tuple(faults.SWEEPS)
    for k in kinds:
        if k not in faults.SWEEPS:
            raise ValueError(f"--kinds: unknown sweep {k!r} (known: {', '.join(faults.SWEEPS)})")
    print(f"sqam faults: {faults.DURATION:.0f} s flights, faults from t = {faults.FAULT_TIME} s "
          f"(survives = h > 0, thrusts in limits, |p - p_t| <= {faults.TRACK_BOUND} m, tilt <= {faults.TILT_BOUND} rad, "
          f"final error <= {faults.SETTLE_BOUND} m)")
    rows = faults.survey(kinds, quick=args.quick, progress=lambda r: print("  " + faults.format_row(r), flush=True))
    summary = faults.summarize(rows)
    for kind, sm in summary.items():
        print(f"  {kind:<8} survives {sm['field']} in {sm['survived']}; fails at {sm['failed']}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"criteria": {"track_bound_m": faults.TRACK_BOUND,
                                                            "settle_bound_m": faults.SETTLE_BOUND,
                                                            "tilt_bound_rad": faults.TILT_BOUND,
                                                            "fault_time_s": faults.FAULT_TIME,
                                                            "duration_s": faults.DURATION},
                                               "rows": rows, "summary": summary}, indent=1))
        print(f"wrote {args.json}")
    return 0


def _fidelity(args: argparse.Namespace) -> int:
    from . import fidelity, variant

    keys = None if args.revert in (None, "all") else tuple(k.strip() for k in args.revert.split(",") if k.strip())
    for k in keys or ():
        variant.deviation(k)
    bundled = fidelity.BUNDLED if args.scenes is None else tuple(s.strip() for s in args.scenes.split(",") if s.strip())
    cmd = "sqam fidelity" + (f" --generated {args.generated}" if args.generated != fidelity.GENERATED_COUNT else "") + \
        (f" --seed {args.seed}" if args.seed != fidelity.GENERATED_SEED else "") + \
        (f" --scenes {args.scenes}" if args.scenes else "") + (f" --revert {args.revert}" if args.revert else "")
    if args.render_only:
        doc = json.loads(Path(args.json).read_text())
    else:
        print(f"sqam fidelity: {len(bundled)} bundled + {args.generated} generated scenes (seed {args.seed}), "
              f"{len(fidelity.configurations(keys))} configurations -> {args.json}", flush=True)
        doc = fidelity.run(args.json, args.generated, args.seed, bundled, keys, progress=lambda m: print(m, flush=True),
                           workers=args.workers)
    print(f"wrote {fidelity.write(doc, args.md, args.json, doc.get('command', cmd) if args.render_only else cmd)} "
          f"({len(doc['flights'])} flights in {args.json})")
    return 0


def _timing_arg(parser) -> None:
    parser.add_argument("--timing", choices=("feasible", "paper"), default=None,
                        help="timing of the planned path: the fastest within the robot's timing: limits (feasible), "
                             "or the paper's s = t / T_d (paper); default: the scenario's timing key, else feasible")


def _variant_arg(parser) -> None:
    parser.add_argument("--variant", choices=("default", "paper"), default="default",
                        help="the method: sqam's default, or the paper's as written (eq. 10c proxy flow, the paper's "
                             "W_px, sigma_co margin, hard HOCBF rows, unbounded eq. 22, s = t / T_d; docs/fidelity.md)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sqam", description="sqam: SQ whole-body planning and safety-critical control")
    ap.add_argument("--version", action="version", version=f"sqam {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="geometry demo figure")
    d.add_argument("--out", default="out/demo", help="output directory")
    d.set_defaults(func=_demo)
    pl = sub.add_parser("plan", help="whole-body plan of a scenario (Voronoi + equilibrium manifold)")
    pl.add_argument("scenario", help="scenario YAML path or bundled name (lab, tree, pillars)")
    pl.add_argument("--json", help="write the Table-1 metrics and their definitions")
    pl.add_argument("--npz", help="write s, z_sys, eef, u, body/obstacle poses and shapes")
    pl.add_argument("--plot", help="write the Fig. 4 style figure (PNG)")
    _timing_arg(pl)
    _variant_arg(pl)
    _planner_arg(pl)
    pl.add_argument("--html", nargs="?", const="replay.html", metavar="OUT.html",
                    help="write the interactive 3D replay of the plan (default replay.html; docs/replay.md)")
    pl.set_defaults(func=_plan)
    r = sub.add_parser("run", help="plan and fly the safety-critical closed loop on the simulator")
    r.add_argument("scenario", help="scenario YAML path or bundled name (lab, tree, pillars)")
    r.add_argument("--out", default="out/run", help="output directory (npz, json, figures)")
    r.add_argument("--json", help="also write the summary here")
    r.add_argument("--settle", type=float, default=5.0, help="seconds of hold at the final target")
    r.add_argument("--seed", type=int, default=1, help="noise seed")
    r.add_argument("--animate", action="store_true", help="also write DIR/mission.gif (top and side views)")
    r.add_argument("--html", action="store_true", help="also write DIR/replay.html, the interactive 3D replay")
    r.add_argument("--mcap", action="store_true", help="also write DIR/flight.mcap (ROS 2 messages; docs/replay.md)")
    r.add_argument("--ablate", default=None, metavar="LIST",
                   help="also fly the mission with 'hocbf' (no HOCBF rows) and/or 'dob' (no DOB) off, comma-separated "
                        "(or 'none'); writes DIR/ablation.json and DIR/ablation.png")
    r.add_argument("--gust-start", type=float, help="move the scenario's fan gust to start at this time [s]")
    r.add_argument("--gust-duration", type=float, help="override the fan gust's duration [s]")
    r.add_argument("--dob-start", choices=("converged", "zero"), default=None,
                   help="the DOB's initial state: at rest on the hold wrench or d^ = 0 (default: the variant's, "
                        "converged for default, zero for paper)")
    _timing_arg(r)
    _variant_arg(r)
    _planner_arg(r)
    r.set_defaults(func=_run)
    b = sub.add_parser("bench", help="the paper's benchmark (Table 1, Fig. 5) against RRT*, MPPI and ellipses")
    b.add_argument("scenarios", nargs="*", help="scenario YAML paths or bundled names")
    b.add_argument("--generated", type=int, default=0, metavar="N",
                   help="also bench N held-out generated scenes (scene i: family i %% k, seed SEED + i // k, as "
                        "`sqam sweep generated`) and print Table 1 over them with the share of scenes where each of "
                        "the paper's orderings holds")
    b.add_argument("--seed", type=int, default=0, help="first seed of the generated scenes")
    b.add_argument("--kinds", help="comma-separated generated families (default: all)")
    b.add_argument("--seeds", type=int, default=3, help="runs per method (seeds 0..N-1)")
    b.add_argument("--json", help="write methods -> per-method summary and per-seed metrics, info and trajectories")
    b.add_argument("--plot", help="write the Fig. 5 style figure (PNG)")
    b.add_argument("--methods", help="comma-separated subset of: proposed,ellipse,ellipse_circumscribed,rrt_star,mppi")
    b.add_argument("--rrt-budget", type=float, default=None, help="RRT* wall-clock budget per run [s] (default 10)")
    b.add_argument("--rrt-iterations", type=int, help="RRT* iteration budget (reproducible); with it the wall-clock budget applies only if --rrt-budget is given")
    b.add_argument("--rrt-motion-validator", choices=("cpp", "ompl"), default="cpp",
                   help="RRT* motion checks: one C++ call per motion (default) or OMPL's discrete validator with a Python call per state")
    b.add_argument("--mppi-steps", type=int, default=800, help="MPPI step cap")
    b.add_argument("--quiet", action="store_true", help="no progress lines")
    b.set_defaults(func=_bench)
    sw = sub.add_parser("sweep", help="Monte-Carlo safety campaign over perturbed scenes, mismatch, wind, noise")
    sw.add_argument("scenario", help="scenario YAML path or bundled name (lab, tree, pillars), or generated[:KIND,...] "
                    "for the seeded scene families (run i: family i %% k, seed seed0 + i // k)")
    sw.add_argument("--runs", type=int, help="number of runs (indices 0..N-1)")
    sw.add_argument("--seed0", type=int, default=0, help="campaign seed; run i draws from Generator(seed0, i)")
    sw.add_argument("--ranges", help="perturbation ranges YAML (default: the bundled sweeps/<scenario>.yaml)")
    sw.add_argument("--workers", type=int, help="local process-pool size (default: the machine's cores; ignored with --scheduler)")
    sw.add_argument("--scheduler", help="Dask distributed scheduler address (needs the 'sweep' extra)")
    sw.add_argument("--out", default="out/sweep", help="output directory (runs.csv, summary.json, histograms.png)")
    sw.add_argument("--resume", action="store_true", help="continue the sweep in --out, skipping finished runs")
    sw.add_argument("--summarize", action="store_true",
                    help="only recompute summary.json and histograms.png from --out's runs.csv (first --runs runs)")
    sw.add_argument("--html", action="store_true",
                    help="with --summarize: also write summary.html with the worst runs' replays (flies them again)")
    sw.add_argument("--only", type=int, help="replay run INDEX alone and print its row (writes nothing in --out)")
    sw.add_argument("--json", help="with --only: also write the row here")
    sw.add_argument("--duration", type=float, help="override the scenario's T_d [s] (quick tests)")
    sw.add_argument("--settle", type=float, help="override the ranges file's run.settle [s]")
    sw.add_argument("--check-every", type=int, default=20, help="independent collision check every N control periods")
    sw.add_argument("--quiet", action="store_true", help="no progress lines")
    _timing_arg(sw)
    _variant_arg(sw)
    sw.set_defaults(func=_sweep)
    f = sub.add_parser("faults", help="fault survival of the closed loop (rotor loss, delay, dropout, stuck servo, late obstacle)")
    f.add_argument("--json", help="write every flight's figures and the per-sweep summary")
    f.add_argument("--quick", action="store_true", help="a few values per sweep")
    f.add_argument("--kinds", help="comma-separated subset of: rotor,delay,dropout,servo0,servo1,servo2,appear")
    f.set_defaults(func=_faults)
    fi = sub.add_parser("fidelity", help="the default against the paper variant, deviation by deviation (docs/fidelity.md)")
    fi.add_argument("--json", default="docs/fidelity.json", help="flight records (resumed: flights present are kept)")
    fi.add_argument("--md", default="docs/fidelity.md", help="the page rendered from them")
    fi.add_argument("--generated", type=int, default=4, help="generated scenes (family i %% 4, seed SEED + i // 4)")
    fi.add_argument("--seed", type=int, default=9100, help="first seed of the generated scenes")
    fi.add_argument("--scenes", help="comma-separated bundled scenes (default: all seven)")
    fi.add_argument("--revert", help="comma-separated deviation keys to revert one at a time (default: all)")
    fi.add_argument("--workers", type=int, default=1, help="flights in parallel processes (the figures do not depend on it)")
    fi.add_argument("--render-only", action="store_true", help="only render --md from --json")
    fi.set_defaults(func=_fidelity)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"sqam {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
