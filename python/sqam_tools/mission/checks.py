"""The independent checks of a flown mission: the ring-disc crossing of the end-effector path,
the clearance of the logged poses, the supervisor's stop (:class:`HoldReport`), loss of control
and the targets' time governor (:class:`GovernorReport`)."""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..model import AerialManipulator
from .options import MissionOptions
from .targets import MissionTargets

LOST_ERROR_M = 1.0   # [m] position error beyond which the flight counts as out of control (chosen)
LOST_TILT_RAD = 1.0  # [rad] |roll| or |pitch| beyond which it does (chosen; ~57 deg)
HOLD_RADIUS_M = 0.5  # [m] a stop counts as held safely when the vehicle stays this close to where it stopped (issue 13)

#: HoldReason codes of the controller's log (controller.hpp), by value.
HOLD_REASONS = ("none", "thrust_saturation", "tracking_error", "tilt", "requested", "blocked")


def ring_crossings(points, center, radius, axis_yaw) -> dict:
    """Where a polyline crosses the ring's disc (plane through `center` normal to the horizontal
    axis at `axis_yaw`): each segment whose endpoints lie on opposite sides of the plane is cut at
    the plane (linear interpolation) and the cut's distance from the centre is compared with the
    radius. Returns passed (some cut inside the radius), the cuts' radial distances and sample
    indices, and the closest approach of any cut."""
    P = np.asarray(points, float)
    c = np.asarray(center, float)
    n = np.array([np.cos(axis_yaw), np.sin(axis_yaw), 0.0])
    s = (P - c) @ n
    k = np.nonzero(np.sign(s[:-1]) * np.sign(s[1:]) < 0)[0]
    if len(k) == 0:
        return {"passed": False, "crossings": 0, "radial_m": [], "index": [], "min_radial_m": float("inf")}
    w = s[k] / (s[k] - s[k + 1])
    cut = P[k] + w[:, None] * (P[k + 1] - P[k])
    r = np.linalg.norm(cut - c, axis=1)
    return {"passed": bool(np.any(r < radius)), "crossings": int(len(k)), "radial_m": r.tolist(),
            "index": k.tolist(), "min_radial_m": float(r.min())}


def eef_positions(am: AerialManipulator, q, theta, every: int = 1) -> np.ndarray:
    """(N, 3) end-effector positions at the logged (q, theta), every `every` samples."""
    return np.array([am.eef_pose(q[k], theta[k])[:3, 3] for k in range(0, len(q), every)])


@dataclass(frozen=True)
class GovernorReport:
    """How much the targets' time governor (sim/closed_loop.hpp) held the mission back; every
    field but ``enabled`` is None for a flight without the governor."""

    enabled: bool
    error_full_m: float | None = None  # [m] full target rate at or below this tracking error
    error_stop_m: float | None = None  # [m] targets stopped at or above it
    extra_s: float | None = None       # [s] flight duration beyond the timed mission's
    max_lag_s: float | None = None     # [s] largest lag of the governed time behind the clock
    stopped_s: float | None = None     # [s] time with the targets' clock stopped
    slowed_s: float | None = None      # [s] time with it below full rate
    finished: bool | None = None       # the governed time reached the last target

    def to_dict(self) -> dict:
        """summary.json's ``governor``: ``{"enabled": false}`` without the governor."""
        if not self.enabled:
            return {"enabled": False}
        return {f.name: getattr(self, f.name) for f in fields(self)}


def governor_report(log: dict, tg: MissionTargets, opts: MissionOptions) -> GovernorReport:
    """How much the targets' time governor held the mission back: the flight's extra duration,
    the largest lag of the governed time behind the clock, the time it spent stopped and whether
    the timed mission was finished (the governed time reached its last target)."""
    if "target_time" not in log:
        return GovernorReport(False)
    t, tau = np.asarray(log["t"]), np.asarray(log["target_time"])
    dt = float(tg.t[1] - tg.t[0]) if len(tg.t) > 1 else 1.0
    rate = np.diff(tau, append=tau[-1] + dt) / dt
    return GovernorReport(True, error_full_m=float(opts.governor_full_m), error_stop_m=float(opts.governor_stop_m),
                          extra_s=float(len(t) * dt - len(tg.t) * dt), max_lag_s=float(np.max(t - tau)),
                          stopped_s=float(np.sum(rate < 1e-9) * dt), slowed_s=float(np.sum(rate < 1.0 - 1e-9) * dt),
                          finished=bool(tau[-1] >= tg.t[-1] - 1e-9))


@dataclass(frozen=True)
class HoldReport:
    """The supervisor's stop in a logged flight; every field but ``stopped`` is None when it did
    not stop."""

    stopped: bool
    index: int | None = None            # log sample of the stop (not in summary.json)
    t_s: float | None = None            # [s] time of the stop
    reason: str | None = None           # HOLD_REASONS name of the controller's HoldReason
    position: list | None = None        # [m] held base position in F_W (x, y, z)
    drift_m: float | None = None        # [m] largest distance from it afterwards
    min_distance_after_m: float | None = None  # [m] independent min clearance afterwards (None: not checked)
    held_safely: bool | None = None     # drift <= HOLD_RADIUS_M and the clearance stayed > 0
    detected_by: str | None = None      # 'supervisor' (the controller's Hold) or 'governor' (the targets' clock stalled)

    def to_dict(self) -> dict:
        """summary.json's ``hold`` (without the log index)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "index"}


def _held(log: dict, k: int, reason: str, by: str, clear_idx, clear_dist, radius: float) -> HoldReport:
    """The HoldReport of a stop at log sample k: where, the drift and the clearance afterwards."""
    q = np.asarray(log["q"])
    pos = q[k, :3]
    drift = float(np.max(np.linalg.norm(q[k:, :3] - pos, axis=1)))
    dmin = None
    if clear_idx is not None and len(clear_idx):
        after = np.asarray(clear_idx) >= k
        dmin = float(np.min(np.asarray(clear_dist)[after])) if after.any() else None
    return HoldReport(True, index=k, t_s=float(log["t"][k]), reason=reason, position=pos.tolist(), drift_m=drift,
                      min_distance_after_m=dmin, held_safely=bool(drift <= radius and (dmin is None or dmin > 0.0)),
                      detected_by=by)


#: A stall: the governed target time advances by less than this fraction of the wall time over
#: MissionOptions.governor_stall_s (the clock creeps where sensor noise moves the tracking error
#: across the governor's error_stop, so "constant" would never be seen).
STALL_RATE = 0.05


def governor_stall(log: dict, stall_s: float) -> int | None:
    """First log sample k such that the governed target time (log 'target_time') advances by less
    than STALL_RATE x stall_s over [t_k, t_k + stall_s], or None (no governor, stall_s <= 0, or no
    such window)."""
    if "target_time" not in log or not stall_s > 0:
        return None
    t, tau = np.asarray(log["t"]), np.asarray(log["target_time"])
    if len(t) < 2:
        return None
    w = int(round(stall_s / float(t[1] - t[0])))
    if w < 1 or w >= len(t):
        return None
    slow = np.nonzero(tau[w:] - tau[:-w] < STALL_RATE * stall_s)[0]
    if not len(slow):
        return None
    k = int(slow[0])  # the window's start; the stall itself starts where the clock's rate drops
    dt = float(t[1] - t[0])
    slow_rate = np.nonzero(np.diff(tau[k:k + w + 1]) < STALL_RATE * dt)[0]
    return k + int(slow_rate[0]) if len(slow_rate) else k


def hold_report(log: dict, clear_idx=None, clear_dist=None, radius: float = HOLD_RADIUS_M,
                stall_s: float = 0.0) -> HoldReport:
    """The stop in a logged flight: the supervisor's (controller log 'mode') or, with `stall_s`,
    the targets' clock stalled for stall_s seconds (:func:`governor_stall`, reason 'blocked'),
    whichever comes first: when and why it stopped, where (the position then), the largest
    distance from it afterwards, the independent minimum clearance afterwards (when given) and
    whether it held safely (drift <= radius, clearance > 0)."""
    mode = np.asarray(log.get("mode", np.zeros((len(log["t"]), 2), np.int32)))
    held = np.nonzero(mode[:, 0] == 1)[0]
    k_stall = governor_stall(log, stall_s)
    if len(held) and (k_stall is None or held[0] <= k_stall):
        k = int(held[0])
        code = int(mode[k, 1])
        return _held(log, k, HOLD_REASONS[code] if 0 <= code < len(HOLD_REASONS) else str(code), "supervisor",
                     clear_idx, clear_dist, radius)
    if k_stall is not None:  # the targets' clock stopped: the vehicle is held off them ('blocked')
        return _held(log, k_stall, "blocked", "governor", clear_idx, clear_dist, radius)
    return HoldReport(False)


def lost_control_at(log: dict, q, track, hold: HoldReport) -> float | None:
    """Loss of control (chosen bounds): position error above LOST_ERROR_M or roll / pitch above
    LOST_TILT_RAD; the first time it happens [s], or None. After the controller stopped and held
    (supervisor), the error is taken against the held pose, not the mission's targets."""
    err_eff = track.copy()
    if hold.stopped:
        k0 = hold.index
        err_eff[k0:] = np.linalg.norm(q[k0:, :3] - np.asarray(hold.position), axis=1)
    lost = (err_eff > LOST_ERROR_M) | np.any(np.abs(q[:, 3:5]) > LOST_TILT_RAD, axis=1) | ~np.isfinite(track)
    return float(log["t"][int(np.argmax(lost))]) if lost.any() else None


def clearance_history(am: AerialManipulator, log: dict, obstacles, every: int = 20, exact_below: float = 0.5):
    """Min robot-obstacle distance [m] at every `every`-th logged sample (AerialManipulator.clearance
    at the logged (q, theta): exact where <= exact_below, a lower bound above; pair -1 when a culled
    pair's bound is the value). Returns (sample indices, distances, (robot SQ, obstacle) of each)."""
    idx = np.arange(0, len(log["q"]), every)
    dist, pair = am.clearance(np.asarray(log["q"])[idx], np.asarray(log["theta"])[idx], obstacles, exact_below)
    return idx, dist, pair
