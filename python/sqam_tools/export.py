"""A flight as an MCAP log with standard ROS 2 messages: ``sqam run SCENARIO --mcap`` writes
``flight.mcap`` (docs/replay.md says why MCAP + ROS 2 rather than Rerun).

The file follows the ROS 2 MCAP conventions (profile ``ros2``, schemas ``ros2msg`` holding the
full message definitions, messages ``cdr``), so ``ros2 bag play`` (storage plugin mcap), RViz
through it, Foxglove and the ``mcap`` CLI open it without sqam. Definitions and CDR come from
``rosbags``' typestore of the ROS 2 Humble messages; the container from ``mcap``. Topics
(times are the simulation's, from 0):

=====================  ======================================  ==========================================
/tf                    tf2_msgs/msg/TFMessage                  world -> base_link (the logged q), and
                                                               base_link -> each robot SQ frame
                                                               (propeller_0..5, link_1, link_2), at every
                                                               sample of trajectory.npz's body_poses
/scene/obstacles       visualization_msgs/msg/MarkerArray      each obstacle SQ as a triangle mesh in
                                                               world, the ring, once at t = 0
/scene/robot           visualization_msgs/msg/MarkerArray      each robot SQ as a triangle mesh in its own
                                                               frame (frame_locked: follows /tf), at t = 0
/thrusts               std_msgs/msg/Float64MultiArray          the six rotor thrusts [N]
/h_co                  std_msgs/msg/Float64                    min h_co over the obstacles (eq. 18-21)
/joints                sensor_msgs/msg/JointState              theta [rad] (joint_1..3)
/target/base           geometry_msgs/msg/PoseStamped           q_t: the base target pose in world
/target/joints         sensor_msgs/msg/JointState              theta_t [rad]
/phase                 std_msgs/msg/String                     the mission phase, at each phase start
=====================  ======================================  ==========================================

/thrusts, /h_co, /joints and /target/* are sampled at the same times as /tf (the npz's pose
stride, 100 Hz at the default 1 kHz loop and ``save(every=10)``). The run's summary is the
file's metadata record ``sqam`` (key ``summary``: its JSON).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .poses import pose3

ROS_STORE = "ROS2_HUMBLE"
WORLD = "world"
BASE = "base_link"
JOINTS = ("joint_1", "joint_2", "joint_3")
MESH = (15, 28)  # (n_eta, n_omega) of the marker meshes

TOPICS = {
    "/tf": "tf2_msgs/msg/TFMessage",
    "/scene/obstacles": "visualization_msgs/msg/MarkerArray",
    "/scene/robot": "visualization_msgs/msg/MarkerArray",
    "/thrusts": "std_msgs/msg/Float64MultiArray",
    "/h_co": "std_msgs/msg/Float64",
    "/joints": "sensor_msgs/msg/JointState",
    "/target/base": "geometry_msgs/msg/PoseStamped",
    "/target/joints": "sensor_msgs/msg/JointState",
    "/phase": "std_msgs/msg/String",
}


def quaternions(R) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w), ROS's order, of rotation matrices (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, float)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(R.shape[:-2] + (4,))


class _Messages:
    """Message construction over a rosbags typestore: ``make(type, **fields)`` fills every field
    not given with its zero value (so the code names only what it sets)."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore

        self.store = get_typestore(getattr(Stores, ROS_STORE))
        self._descs: dict = {}

    def make(self, typename: str, **given):
        descs = self._descs.get(typename)
        if descs is None:
            descs = self._descs[typename] = dict(self.store.fielddefs[typename][1])  # ordered as defined
        for k in given:
            if k not in descs:
                raise KeyError(f"{typename} has no field {k!r}")
        return self.store.types[typename](**{n: given[n] if n in given else self._zero(d) for n, d in descs.items()})

    def _zero(self, desc):
        kind, arg = desc[0], desc[1]
        if kind == 1:  # base type
            base = arg[0]
            return "" if base == "string" else (False if base == "bool" else 0)
        if kind == 2:  # message
            return self.make(arg)
        if kind == 3:  # fixed array
            sub, n = arg
            if sub[0] == 1 and sub[1][0] != "string":
                return np.zeros(n, dtype=self._np(sub[1][0]))
            return [self._zero(sub) for _ in range(n)]
        if kind == 4:  # sequence
            sub = arg[0]
            if sub[0] == 1 and sub[1][0] != "string":
                return np.zeros(0, dtype=self._np(sub[1][0]))
            return []
        raise ValueError(f"unknown field kind {kind}")

    @staticmethod
    def _np(base: str):
        return {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
                "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
                "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64}[base]

    def msgdef(self, typename: str) -> str:
        return self.store.generate_msgdef(typename, ros_version=2)[0]

    def cdr(self, msg, typename: str) -> bytes:
        return bytes(self.store.serialize_cdr(msg, typename))

    # -- the pieces ---------------------------------------------------------------------------
    def time(self, t: float):
        ns = int(round(t * 1e9))
        return self.make("builtin_interfaces/msg/Time", sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(self, t: float, frame: str):
        return self.make("std_msgs/msg/Header", stamp=self.time(t), frame_id=frame)

    def vector(self, p):
        return self.make("geometry_msgs/msg/Vector3", x=float(p[0]), y=float(p[1]), z=float(p[2]))

    def quaternion(self, q):
        """q = (x, y, z, w), ROS's order."""
        return self.make("geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def transform(self, header, child: str, p, q):
        tr = self.make("geometry_msgs/msg/Transform", translation=self.vector(p), rotation=self.quaternion(q))
        return self.make("geometry_msgs/msg/TransformStamped", header=header, child_frame_id=child, transform=tr)

    def pose(self, p, q):
        return self.make("geometry_msgs/msg/Pose",
                         position=self.make("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=float(p[2])),
                         orientation=self.quaternion(q))

    def pose_of(self, T):
        return self.pose(T[:3, 3], quaternions(T[None, :3, :3])[0])

    def joints(self, header, theta):
        return self.make("sensor_msgs/msg/JointState", header=header, name=list(JOINTS),
                         position=np.asarray(theta, np.float64))

    def mesh_marker(self, ns: str, ident: int, frame: str, shape, rgba, T=None, locked: bool = False):
        """TRIANGLE_LIST marker of an SQ (shape = a1, a2, a3, eps1, eps2) in `frame`, placed by T."""
        from .replay import sq_mesh

        V, F = sq_mesh(shape[:3], shape[3:], *MESH)
        P = V[F.ravel()]
        pts = [self.make("geometry_msgs/msg/Point", x=float(x), y=float(y), z=float(z)) for x, y, z in P]
        return self.make("visualization_msgs/msg/Marker", header=self.header(0.0, frame), ns=ns, id=ident,
                         type=11, action=0, pose=self.pose_of(np.eye(4) if T is None else T),  # 11: TRIANGLE_LIST
                         scale=self.make("geometry_msgs/msg/Vector3", x=1.0, y=1.0, z=1.0),
                         color=self.make("std_msgs/msg/ColorRGBA", r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
                         frame_locked=locked, points=pts)


def write_mcap(npz_path, path, obstacle_names=(), robot_names=None, summary: dict | None = None) -> Path:
    """flight.mcap from a saved trajectory.npz (:func:`sqam_tools.mission.save`)."""
    from mcap.writer import CompressionType, Writer

    from .control import ROBOT_SQ_NAMES

    robot_names = tuple(robot_names or ROBOT_SQ_NAMES)
    with np.load(npz_path) as z:
        d = {k: z[k] for k in z.files}
    M = _Messages()
    t_log, bt = d["t"], d["body_poses_t"]
    k_log = np.searchsorted(t_log, bt)
    if not np.allclose(t_log[k_log], bt, rtol=0, atol=1e-9):
        raise ValueError(f"{npz_path}: body_poses_t are not logged sample times")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="sqam_tools.export")
        ch = {}
        for topic, typ in TOPICS.items():
            sid = w.register_schema(name=typ, encoding="ros2msg", data=M.msgdef(typ).encode())
            ch[topic] = (w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid), typ)
        seq = {topic: 0 for topic in TOPICS}

        def put(topic: str, t: float, msg):
            cid, typ = ch[topic]
            ns = int(round(t * 1e9))
            w.add_message(channel_id=cid, log_time=ns, publish_time=ns, sequence=seq[topic], data=M.cdr(msg, typ))
            seq[topic] += 1

        # the scene, once
        obs = [M.mesh_marker("obstacles", j, WORLD, s, (0.6, 0.6, 0.6, 1.0), T)
               for j, (s, T) in enumerate(zip(d["obstacle_shapes"].reshape(-1, 5), d["obstacle_poses"].reshape(-1, 4, 4)))]
        if "ring_center" in d:
            from .replay import _ring_points

            ring = _ring_points({"center": d["ring_center"], "radius": float(d["ring_radius"]),
                                 "axis_yaw": float(d["ring_axis_yaw"])})
            obs.append(M.make("visualization_msgs/msg/Marker", header=M.header(0.0, WORLD), ns="ring", id=0, type=4,
                              action=0, pose=M.pose_of(np.eye(4)),  # 4: LINE_STRIP
                              scale=M.make("geometry_msgs/msg/Vector3", x=0.01),
                              color=M.make("std_msgs/msg/ColorRGBA", r=0.85, g=0.15, b=0.15, a=1.0),
                              points=[M.make("geometry_msgs/msg/Point", x=float(x), y=float(y), z=float(z))
                                      for x, y, z in ring]))
        put("/scene/obstacles", 0.0, M.make("visualization_msgs/msg/MarkerArray", markers=obs))
        colours = [(0.12, 0.47, 0.71, 1.0)] * 6 + [(1.0, 0.5, 0.05, 1.0), (0.17, 0.63, 0.17, 1.0)]
        put("/scene/robot", 0.0, M.make("visualization_msgs/msg/MarkerArray", markers=[
            M.mesh_marker("robot", i, robot_names[i], s, colours[i], locked=True)
            for i, s in enumerate(d["body_shapes"])]))
        # the phases
        for n, t0 in zip(d["phase_names"], d["phase_t0"]):
            put("/phase", float(t0), M.make("std_msgs/msg/String", data=str(n)))
        # the flight: every transform of a sample shares its header; quaternions in one batch
        q, q_t, th, th_t = d["q"], d["q_t"], d["theta"], d["theta_t"]
        Tb = np.array([pose3(q[k, :3], q[k, 3:6]) for k in k_log])
        rel = np.linalg.inv(Tb)[:, None] @ d["body_poses"]            # base_link -> each robot SQ
        qb, qr = quaternions(Tb[:, :3, :3]), quaternions(rel[..., :3, :3])
        Tt = np.array([pose3(q_t[k, :3], q_t[k, 3:6]) for k in k_log])
        qt = quaternions(Tt[:, :3, :3])
        for s, (t, k) in enumerate(zip(bt, k_log)):
            t = float(t)
            hw, hb = M.header(t, WORLD), M.header(t, BASE)
            tfs = [M.transform(hw, BASE, Tb[s, :3, 3], qb[s])]
            tfs += [M.transform(hb, robot_names[i], rel[s, i, :3, 3], qr[s, i]) for i in range(len(robot_names))]
            put("/tf", t, M.make("tf2_msgs/msg/TFMessage", transforms=tfs))
            put("/thrusts", t, M.make("std_msgs/msg/Float64MultiArray", data=np.asarray(d["T"][k], np.float64)))
            put("/h_co", t, M.make("std_msgs/msg/Float64", data=float(d["h_min"][k])))
            put("/joints", t, M.joints(hb, th[k]))
            put("/target/joints", t, M.joints(hb, th_t[k]))
            put("/target/base", t, M.make("geometry_msgs/msg/PoseStamped", header=hw, pose=M.pose(Tt[s, :3, 3], qt[s])))
        meta = {"obstacles": json.dumps(list(obstacle_names)), "robot_frames": json.dumps(list(robot_names))}
        if summary is not None:
            meta["summary"] = json.dumps(summary)
        w.add_metadata("sqam", meta)
        w.finish()
    return path


def write_run_mcap(result, out_dir) -> Path:
    """out_dir/flight.mcap of a saved mission (after :func:`sqam_tools.mission.save`)."""
    out = Path(out_dir)
    return write_mcap(out / "trajectory.npz", out / "flight.mcap",
                      obstacle_names=[o.name for o in result.scenario.obstacles], summary=result.summary.to_dict())
