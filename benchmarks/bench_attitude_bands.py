"""Run: ``python benchmarks/bench_attitude_bands.py`` (package installed).

Controller step time with the attitude/altitude bands on (default) vs off (+inf), A/B alternated in one run."""
import numpy as np, sqam_tools as st
am = st.AerialManipulator()
box = lambda c: (st.Superquadric([0.2, 0.155, 0.515], [0.1, 0.1]), st.pose3(c))
obs = [box([1.3, 0.0, 1.0]), box([0.0, 0.9, 1.0]), box([0.6, -0.8, 1.0])]
sc = {"gust_peak": 2.0, "gust_direction": [1.0, 0.0, 0.0], "gust_start": 1.0, "gust_duration": 3.0, "seed": 3}
res = {"on": [], "off": []}
for rnd in range(3):
    for name, safety in (("on", {}), ("off", {"attitude_rate_band": np.inf, "altitude_rate_band": np.inf})):
        log = st.simulate_controlled(am, duration=6.0, q_t=[1.0, 0.2, 1.0, 0, 0, 0], obstacles=obs, scenario=sc, safety=safety)
        res[name].append(np.asarray(log["timing_ns"])[:, [4, 2]])
for name, v in res.items():
    t = np.concatenate(v)
    tot, qp = t[:, 0] / 1e3, t[:, 1] / 1e3
    print(f"bands {name:3}: step p50 {np.median(tot):.2f} us p99 {np.percentile(tot, 99):.2f} us | "
          f"QP p50 {np.median(qp):.2f} us p99 {np.percentile(qp, 99):.2f} us ({len(tot)} steps)")
