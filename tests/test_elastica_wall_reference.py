"""Elastica below a wall: the closed forms against whole-rod shooting (no engine involved)."""

import math

import numpy as np
import pytest

from rodcont.problems import elastica_wall_reference as R

H = 0.1
TOUCH, LC, FL = R.touch(H), R.line_contact_start(H), R.lift_off(H)


def _close(shot_values, ref, keys, tol):
    for k in keys:
        assert abs(shot_values[k] - ref[k]) <= tol, (k, shot_values[k], ref[k])


def test_touch_closed_form_vs_shooting():
    shot = R.shoot_touch(H)
    # measured: P 4.6e-12, shortening 2e-15, end moment 3e-13
    assert abs(shot.P - TOUCH["P"]) <= 5e-11
    _close(shot.values, TOUCH, ["end_shortening", "end_moment", "Q"], 1e-11)
    assert abs(shot.values["top_position"] - 0.5) < 1e-12  # the midpoint touches
    assert 4 * math.pi**2 < TOUCH["P"] < 4 * math.pi**2 * 1.02


def test_line_contact_start_closed_form_vs_shooting():
    shot = R.shoot_line_contact_start(H)
    # measured: P 3.3e-11 (2e-13 relative), N 1.3e-11, shortening 9e-15
    assert abs(shot.P - LC["P"]) <= 3e-10
    _close(shot.values, LC, ["N", "end_shortening"], 1e-10)
    # the clamp is reached flat and at height 0 without imposing it
    assert abs(shot.values["clamp_angle"]) < 1e-12 and abs(shot.values["clamp_height"]) < 1e-12
    assert abs(shot.values["contact_angle"]) < 1e-12
    assert abs(LC["end_moment"]) < 1e-14 and abs(LC["contact_moment"]) < 1e-14


@pytest.mark.parametrize("P", [39.6, 39.95])
def test_free_closed_form_vs_shooting(P):
    shot = R.shoot_free(P, H)
    ref = R.free(P, H)
    # measured: end moment 1.1e-11, the rest <= 6e-13
    _close(shot.values, ref, ["end_shortening", "wall_gap", "Q"], 1e-11)
    _close(shot.values, ref, ["end_moment", "contact_moment"], 1e-10)
    assert shot.hamiltonian_spread() < 1e-9  # measured 1.7e-11


@pytest.mark.parametrize("P", [45.0, 80.0, 120.0, 150.0])
def test_point_closed_form_vs_shooting(P):
    shot = R.shoot_point(P, H)  # contact position and the force jump are unknowns
    ref = R.point(P, H)
    # measured (P = 150, the worst): N 7.5e-12, Q 3.8e-12, end moment 5.9e-12, s_c 1.7e-13
    _close(shot.values, ref, ["N", "Q", "end_shortening", "end_moment", "contact_moment"], 1e-10)
    assert abs(shot.values["contact_position"] - 0.5) < 1e-11
    assert ref["N"] > 0 and ref["contact_moment"] < 0  # pushed down, rod below the wall
    assert shot.hamiltonian_spread() < 1e-9  # each piece: measured <= 6e-11
    # the rod stays below the wall
    assert np.max(shot.state(np.linspace(0, 1, 401))[:, 3]) <= H + 1e-12


@pytest.mark.parametrize("P", [160.0, 250.0, 340.0])
def test_line_closed_form_vs_shooting(P):
    shot = R.shoot_line(P, H)
    ref = R.line(P, H)
    # measured (P = 340): N 1.5e-11, lengths 1e-13, shortening 2e-14
    _close(shot.values, ref, ["N", "end_shortening", "flat_length", "free_length"], 1e-10)
    assert abs(shot.values["edge_force_right"] - ref["N"]) < 1e-10  # symmetric, not imposed
    assert abs(shot.values["free_length_right"] - ref["free_length"]) < 1e-10
    # clamped at s = 1 and tangent to the wall at the edge, though only m was imposed there
    assert abs(shot.values["edge_angle"]) < 1e-12 and abs(shot.values["clamp_angle"]) < 1e-12
    assert ref["N"] > 0
    assert shot.hamiltonian_spread() < 1e-8  # measured 4e-10
    assert np.max(shot.state(np.linspace(0, 1, 401))[:, 3]) <= H + 1e-12


def test_phases_join():
    # touch: the point branch starts with N = 0 on the free solution
    start = R.point_at_beta(0.0, H)
    assert abs(start["P"] - TOUCH["P"]) < 1e-10 and start["N"] == 0.0
    assert abs(start["end_shortening"] - TOUCH["end_shortening"]) < 1e-13
    # LC: the line branch starts with l = 0, each edge carries half the point force
    first = R.line_at_k(LC["k"], H)
    assert abs(first["P"] - LC["P"]) < 1e-10 and abs(first["flat_length"]) < 1e-13
    assert abs(2 * first["N"] - LC["N"]) < 1e-10
    assert abs(first["end_shortening"] - LC["end_shortening"]) < 1e-14
    # the route: touch < LC < lift-off, forces and flat length grow with P
    Ps = np.linspace(TOUCH["P"] + 1, LC["P"] - 1, 7)
    assert np.all(np.diff([R.point(P, H)["N"] for P in Ps]) > 0)
    Pl = np.linspace(LC["P"] + 1, FL["P"], 7)
    lines = [R.line(P, H) for P in Pl]
    assert np.all(np.diff([r["flat_length"] for r in lines]) > 0)
    assert np.all(np.diff([r["N"] for r in lines]) > 0)


def test_small_wall_height_limit():
    # linear theory: touch at 4π², LC at 16π², P (1 - l)² = 16π² on the line branch
    h = 1e-4
    assert abs(R.touch(h)["P"] / (4 * math.pi**2) - 1) < 1e-7
    assert abs(R.line_contact_start(h)["P"] / (16 * math.pi**2) - 1) < 1e-7
    r = R.line(300.0, h)
    assert abs(r["P"] * (1 - r["flat_length"]) ** 2 / (16 * math.pi**2) - 1) < 1e-7
    # at h = 0.1, P (1 - l)² is not fixed: it drifts by ~2 % from LC to the lift-off
    assert 0.01 < 1 - FL["P_L2"] / R.line_at_k(LC["k"], H)["P_L2"] < 0.03


def test_lift_off_is_subcritical():
    # the flat part, a clamped-clamped column under P, buckles off the wall at √P l = 2π;
    # the branch born there (a hanging arch between two point contacts) goes to lower P
    assert abs(math.sqrt(FL["P"]) * FL["flat_length"] - 2 * math.pi) < 1e-12
    near, far = R.lifted(1e-4, H), R.lifted(0.05, H)
    assert 0 < FL["P"] - near["P"] < 0.1 < FL["P"] - far["P"]
    assert abs(near["contact_position"] - FL["free_length"]) < 1e-3
    c = far
    a = c["contact_position"]
    shot = R.shoot_two_contacts(
        c["P"], H, guess=[c["end_moment"], c["N"], a, 0.0, 1 - 2 * a, -c["N"]]
    )
    # measured: end moment 4.5e-12, N 1.4e-11, shortening 1e-14
    _close(shot.values, c, ["end_moment", "N", "contact_position", "end_shortening"], 1e-10)
    assert abs(shot.values["Q_middle"]) < 1e-10 and shot.values["sag"] > 0.01
    assert c["N"] > 0
