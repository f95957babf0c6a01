"""The task sequence's free parameters (:class:`MissionOptions`) and their validation."""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


#: MissionOptions.dob_start values.
DOB_STARTS = ("converged", "zero")


@dataclass
class MissionOptions:
    """The task sequence's free parameters (the paper gives none of them; all chosen)."""

    start_drop: float = 0.5        # [m] take-off starts this far below h_t
    takeoff_s: float = 5.0         # [s] take-off rise
    stowed: tuple = (0.0, 0.0, 2.4)  # [rad] arm pose during take-off (link 2 folded back, 137.5 deg)
    deploy_s: float = 3.0          # [s] stowed -> plan start joint angles
    ramp_s: float = 2.0            # [s] cosine speed ramps at both ends of the approach / return legs
    insert_depth: float = 0.04     # [m] end-effector travel past the ring centre along its axis
    insert_s: float = 2.0          # [s] insert and withdraw durations
    grasp_rise: float = 0.03       # [m] ascent with the end-effector in the ring (< ring radius 0.06)
    ascend_s: float = 2.0          # [s]
    return_s: float | None = None  # [s] T_d of the return leg (None: the scenario's T_d)
    return_tolerance_m: float = 0.10  # [m] 'returned': final position error below this
    # Time governor of the targets (sim/closed_loop.hpp): their clock slows while the vehicle is
    # more than governor_full_m from its target and stops at governor_stop_m, so a gust or the
    # barrier makes the mission wait instead of leaving the vehicle behind a target that runs on
    # (which then asks for the plan's lateral and yaw motion at the wrong place along the path).
    governor: bool = True
    governor_full_m: float = 0.05  # [m] full rate at or below (the 5 cm tracking bar of issue 13)
    governor_stop_m: float = 0.25  # [m] stopped at or above (half the supervisor's loc_target_error)
    governor_extra_s: float = 60.0  # [s] the flight may last this much longer than the timed mission
    # The targets' clock stopped this long in a row: the mission counts as stopped, reason
    # 'blocked' (found by the governor; the supervisor's loc_target_error never sees it, since
    # the governor keeps the targets within governor_stop_m of the vehicle). 0: never.
    governor_stall_s: float = 10.0  # [s]
    #: The DOB's initial state (eq. 15's filters; issue 18): 'converged' (default) starts them at
    #: rest on the plant's hold wrench at the start pose, as after a long hover on the ground or
    #: in the air (the arm's weight torque and any mass error already estimated); 'zero' starts
    #: them at d^ = 0, so the first seconds of the take-off carry the estimation transient
    #: (docs/model.md "Stability of the DOB loop").
    dob_start: str = "converged"

    def validate(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "stowed":
                a = np.asarray(v, float)
                if a.shape != (3,) or not np.all(np.isfinite(a)):
                    raise ValueError(f"mission.stowed = {v!r}: expected 3 finite joint angles [rad]")
                continue
            if v is None and f.name == "return_s":
                continue
            if f.name == "dob_start":
                if v not in DOB_STARTS:
                    raise ValueError(f"mission.dob_start = {v!r}: expected one of {', '.join(DOB_STARTS)}")
                continue
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"mission.{f.name} = {v!r}: expected a finite number >= 0")
        for name in ("takeoff_s", "deploy_s", "insert_s", "ascend_s", "return_tolerance_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"mission.{name} = {getattr(self, name)!r}: must be > 0")
        if self.return_s is not None and self.return_s <= 0:
            raise ValueError(f"mission.return_s = {self.return_s!r}: must be > 0")
        if not isinstance(self.governor, bool):
            raise ValueError(f"mission.governor = {self.governor!r}: expected true or false")
        if not self.governor_stop_m > self.governor_full_m:
            raise ValueError(f"mission.governor_stop_m = {self.governor_stop_m!r}: must be > governor_full_m "
                             f"({self.governor_full_m!r})")


def mission_options(d: dict | MissionOptions | None) -> MissionOptions:
    if isinstance(d, MissionOptions):
        o = d
    else:
        known = {f.name for f in fields(MissionOptions)}
        for k in (d or {}):
            if k not in known:
                raise ValueError(f"mission: unknown option {k!r} (expected one of {', '.join(sorted(known))})")
        o = MissionOptions(**(d or {}))
    o.validate()
    return o
