# Corners in a narrow passage (paper sec. 4, Table 1 row "Ellipse": inscribed ellipses cut
# corners). Three 0.8 m crates turned by 45 deg stand in a column across the way: between the
# lower two the corners leave a 0.70 m slot on the straight line from the start to the target, too
# narrow for the 0.78 m vehicle; between the upper two a 1.2 m passage. The SQ planner goes round
# through the wide passage; the ellipse ablation (each crate replaced by the inscribed ellipse,
# which cuts each corner by 0.17 m and so sees a 1.03 m slot) flies into the corners (its plan's
# true minimum distance is negative: python/tests/test_baselines.py). Two posts beside the column
# give the Voronoi graph vertices near the start and the target. Layout chosen for sqam.
name: corners
robot: am.yaml
workspace: [-3.2, 3.2, -1.8, 3.6]
altitude: 1.0
duration: 30.0
obstacles:
  - {name: crate_low,  a: [0.4, 0.4, 1.2], eps: [0.1, 0.1], position: [0.0, -0.915685, 1.2], yaw: 0.785398}
  - {name: crate_mid,  a: [0.4, 0.4, 1.2], eps: [0.1, 0.1], position: [0.0, 0.915685, 1.2], yaw: 0.785398}
  - {name: crate_high, a: [0.4, 0.4, 1.2], eps: [0.1, 0.1], position: [0.0, 3.247056, 1.2], yaw: 0.785398}
  - {name: post_w, a: [0.2, 0.2, 1.2], eps: [0.1, 1.0], position: [-2.2, 1.6, 1.2]}
  - {name: post_e, a: [0.2, 0.2, 1.2], eps: [0.1, 1.0], position: [2.2, 1.6, 1.2]}
start: [-2.4, 0.0, 0.0, 0.0, 0.0]
target: [2.2, 0.0, 0.0]
