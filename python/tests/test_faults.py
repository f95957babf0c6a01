"""Fault injection through the bindings (sim/plant.hpp): the PlantConditions fault fields, their
validation naming the field, each fault's effect on the plant, obstacles that appear mid-flight
(appear_times), and the closed loop under each fault: finite thrusts in [T_min, T_max] and a
status that is one of the documented outcomes (with slack reported whenever it says relaxed)."""
import numpy as np
import pytest

import sqam_tools as st
from sqam_tools import _core
from sqam_tools.model import scenario_from

FAULT_FIELDS = ("measurement_delay", "dropout_start", "dropout_duration", "rotor_fault_index", "rotor_fault_time",
                "rotor_fault_efficiency", "servo_stuck_index", "servo_stuck_time")
OK = (_core.Status.solved.value, _core.Status.solved_relaxed.value)


def test_fault_fields_are_bound():
    for f in FAULT_FIELDS:
        assert f in _core.PlantConditions._fields
    sc = _core.PlantConditions()
    assert sc.rotor_fault_index == -1 and sc.servo_stuck_index == -1 and sc.measurement_delay == 0.0
    assert _core.Scenario is _core.PlantConditions  # the deprecated name: an alias, not a second class


@pytest.mark.parametrize("field,value", [("measurement_delay", -0.01), ("measurement_delay", 0.5),
                                         ("dropout_duration", float("nan")), ("dropout_start", -1.0),
                                         ("rotor_fault_index", 6), ("rotor_fault_efficiency", 1.2),
                                         ("rotor_fault_time", float("inf")), ("servo_stuck_index", -3),
                                         ("servo_stuck_time", -0.1)])
def test_bad_fault_values_name_the_field(am, field, value):
    with pytest.raises(ValueError, match=f"scenario.{field}"):
        _core.Plant(am.core, am.plant_settings, scenario_from({field: value}))


def _hover_plant(am, **faults):
    p = _core.Plant(am.core, am.plant_settings, scenario_from(faults))
    s = _core.PlantState()
    s.p = [0, 0, 1]
    p.reset(s)
    s.thrust = p.hover_thrust(np.zeros(3))
    p.reset(s)
    return p


def test_delay_and_dropout_through_bindings(am):
    ref, late, lost = _hover_plant(am), _hover_plant(am, measurement_delay=0.007), \
        _hover_plant(am, dropout_start=0.0505, dropout_duration=0.02)
    T = ref.state.thrust + np.array([0.4, 0, 0, -0.4, 0, 0])
    q_ref, q_late, q_lost = [], [], []
    for _ in range(120):
        q_ref.append(ref.measure()[0])
        q_late.append(late.measure()[0])
        q_lost.append(lost.measure()[0])
        for p in (ref, late, lost):
            p.step(T, np.zeros(3), 1e-3, 2)
    q_ref, q_late, q_lost = map(np.array, (q_ref, q_late, q_lost))
    np.testing.assert_array_equal(q_late[7:], q_ref[:-7])
    np.testing.assert_array_equal(q_late[:7], np.tile(q_ref[0], (7, 1)))
    np.testing.assert_array_equal(q_lost[51:71], np.tile(q_ref[50], (20, 1)))  # samples 51..70 lost
    np.testing.assert_array_equal(q_lost[71:], q_ref[71:])
    assert np.abs(q_ref[70] - q_ref[50]).max() > 0  # the vehicle did move meanwhile


def test_rotor_fault_and_stuck_servo_through_bindings(am):
    p = _hover_plant(am, rotor_fault_index=4, rotor_fault_time=0.01, rotor_fault_efficiency=0.25,
                     servo_stuck_index=1, servo_stuck_time=0.0495)
    T_h = p.state.thrust.copy()
    for _ in range(50):
        p.step(T_h, [0.0, 0.7, 0.0], 1e-3, 2)
    th_stuck = p.state.theta[1]
    assert abs(p.state.theta_dot[1]) == 0.0 and abs(th_stuck) > 1e-3
    for _ in range(100):
        p.step(T_h, [0.0, 0.7, 0.0], 1e-3, 2)
    assert p.state.theta[1] == th_stuck
    assert p.state.thrust[4] == pytest.approx(0.25 * T_h[4], rel=1e-9)
    np.testing.assert_allclose(np.delete(p.state.thrust, 4), np.delete(T_h, 4), rtol=1e-12)


def _target(t):
    return np.array([0.0, min(0.5, 0.4 * t), 1.0, 0, 0, 0])


def _box():
    return (st.Superquadric([0.2, 0.155, 0.515], [0.1, 0.1]), st.pose3([0.0, 0.85, 1.0]))


@pytest.mark.parametrize("faults", [
    {"measurement_delay": 0.03},
    {"dropout_start": 0.5, "dropout_duration": 0.3},
    {"rotor_fault_index": 1, "rotor_fault_time": 0.4, "rotor_fault_efficiency": 0.3},
    {"rotor_fault_index": 3, "rotor_fault_time": 0.4, "rotor_fault_efficiency": 0.0},
    {"servo_stuck_index": 2, "servo_stuck_time": 0.3},
], ids=lambda d: ",".join(d))
def test_closed_loop_under_faults_stays_finite_and_truthful(am, faults):
    log = st.simulate_controlled(am, duration=1.5, q_t=_target, theta_t=lambda t: [-min(1.0, t), 0.5, 0.0],
                                 obstacles=[_box()], q0=[0, 0, 1, 0, 0, 0], scenario=faults)
    T = log["T_cmd"]
    assert np.all(np.isfinite(T)) and np.all(np.isfinite(log["q_d"])) and np.all(np.isfinite(log["theta_d"]))
    assert T.min() >= 1.0 - 1e-6 and T.max() <= 15.0 + 1e-6
    relaxed = log["status"] == _core.Status.solved_relaxed.value
    assert np.all(log["slack"][relaxed] > 0)
    assert np.all(log["slack"][log["status"] == _core.Status.solved.value] == 0)


def test_obstacle_appearing_mid_flight(am):
    sphere = (st.Superquadric([0.15, 0.15, 0.15], [1.0, 1.0]), st.pose3([0.0, 0.62, 1.0]))
    kw = dict(duration=1.5, q_t=_target, obstacles=[_box(), sphere], q0=[0, 0, 1, 0, 0, 0])
    late = st.simulate_controlled(am, appear_times=[0.0, 0.6], **kw)
    never = st.simulate_controlled(am, appear_times=[0.0, np.inf], **kw)
    k = int(round(0.6 / 1e-3))
    # Before it appears the flights are identical; from then on the sphere is in the QP.
    np.testing.assert_array_equal(late["T_cmd"][:k], never["T_cmd"][:k])
    assert np.all(late["h_pair"][:k, 1] != 1)
    assert np.any(late["h_pair"][k:, 1] == 1)
    assert np.all(never["h_pair"][:, 1] != 1)
    assert np.all(np.isin(late["status"], OK))
    assert late["T_cmd"].min() >= 1.0 - 1e-6 and late["T_cmd"].max() <= 15.0 + 1e-6
    with pytest.raises(ValueError, match="appear_times"):
        st.simulate_controlled(am, appear_times=[0.0], **kw)
    with pytest.raises(ValueError, match="NaN"):
        st.simulate_controlled(am, appear_times=[0.0, np.nan], **kw)


# ----------------------------------------------------------------------------- fault survival (faults.py)
def test_fault_survival_criteria_separate_good_and_bad_flights(am):
    from sqam_tools import faults

    ok = faults.flight(am, {})
    assert ok["survived"], ok["failed"]
    assert ok["min_h"] > 0 and ok["min_distance_m"] > 0 and ok["max_tracking_error_m"] < faults.TRACK_BOUND
    # A 1 s lost link mid-move: the vehicle drifts off (the tracking criteria catch it).
    lost = faults.flight(am, {"dropout_start": faults.FAULT_TIME, "dropout_duration": 1.0})
    assert not lost["survived"] and "track" in lost["failed"]
    # The sphere seen only when it already touches the robot: a collision, found by both h and
    # the independent closest-points check; the commands stay within limits all along.
    late = faults.flight(am, {}, appear_time=2.5)
    assert "h>0" in late["failed"] and late["min_distance_m"] < 0 and late["appear_gap_m"] < 0
    assert "thrust" not in late["failed"]


def test_sqam_faults_cli_rejects_unknown_sweeps(capsys):
    from sqam_tools.cli import main

    assert main(["faults", "--kinds", "rotor,bogus"]) == 2
    assert "bogus" in capsys.readouterr().err
