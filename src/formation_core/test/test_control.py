"""The control law (formation_core.control) against analytic facts of eqs. 19-23 and Zhao's law."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from formation_core.affine import stress_matrix, zhao_example
from formation_core.control import (
    FormationLaw,
    Reference,
    WorldSample,
    accelerations,
    needs_affine,
    sensed_pairs,
    step_agents,
)
from formation_core.gains import ControllerGains
from formation_core.obstacles import Circle


def _law(method: str = "affine", **gains) -> tuple[FormationLaw, np.ndarray]:
    nominal, edges, leaders = zhao_example()
    mask = np.zeros(7, dtype=bool)
    mask[leaders] = True
    g = dataclasses.replace(ControllerGains(), **gains)
    stress = stress_matrix(nominal, edges)
    law = FormationLaw(method, g, stress, mask, u_max=1e9, v_min=0.0, v_max=1e9, agent_radius=1.0)
    return law, nominal


def _affine_state(nominal: np.ndarray, rng: np.random.Generator):
    A = rng.normal(size=(2, 2)) + 3 * np.eye(2)
    dA, ddA = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
    b, db, ddb = rng.normal(size=2) * 50, rng.normal(size=2) * 10, rng.normal(size=2)
    return nominal @ A.T + b, nominal @ dA.T + db, nominal @ ddA.T + ddb


def test_at_the_affine_image_every_agent_commands_the_maneuver_acceleration() -> None:
    """p = p*, v = v*, neighbours' a = a*: leaders (eq. 21) and followers (Zhao) give u = a*."""
    rng = np.random.default_rng(1)
    law, nominal = _law("affine")
    p, v, a = _affine_state(nominal, rng)
    world = WorldSample(p, v, a, np.ones(7, dtype=bool))
    ref = Reference(p, v, a, p.mean(0), v.mean(0), a.mean(0), ())
    u, apf = accelerations(law, np.arange(7), p, v, world, ref, 0.0)
    np.testing.assert_allclose(u, a, atol=1e-9)
    np.testing.assert_array_equal(apf, 0.0)


def test_followers_are_pulled_back_to_the_affine_image() -> None:
    rng = np.random.default_rng(2)
    law, nominal = _law("affine")
    p, v, a = _affine_state(nominal, rng)
    world = WorldSample(p, v, np.zeros_like(a), np.ones(7, dtype=bool))
    ref = Reference(p, v, np.zeros_like(a), p.mean(0), v.mean(0), np.zeros(2), ())
    shifted = p.copy()
    shifted[5] += [4.0, -2.0]
    world2 = WorldSample(shifted, v, np.zeros_like(a), np.ones(7, dtype=bool))
    u, _ = accelerations(law, np.array([5]), shifted[[5]], v[[5]], world2, ref, 0.0)
    # Zhao: u_5 = -(kp / gamma_5) * gamma_5 * delta_5 (neighbours unchanged) = -kp * delta.
    np.testing.assert_allclose(u[0], -law.gains.kp_follower * np.array([4.0, -2.0]), atol=1e-9)
    del world


def test_saturation_bounds_the_command_and_keeps_safety_first() -> None:
    law, nominal = _law("proposed", lambda_iv=0.0)
    law = dataclasses.replace(law, u_max=5.0)
    p = nominal * 10.0
    v = np.tile([45.0, 0.0], (7, 1))
    target = p + np.array([0.0, 500.0])  # far target: tracking saturates
    world = WorldSample(p, v, np.zeros_like(p), np.ones(7, dtype=bool))
    wall = Circle(center=(p[0, 0] + 40.0, p[0, 1] + 1.0), radius=3.0, id="w")
    ref = Reference(target, v, np.zeros_like(p), p.mean(0), v[0], np.zeros(2), (wall,))
    u, _ = accelerations(law, np.arange(7), p, v, world, ref, 0.0)
    assert np.all(np.linalg.norm(u, axis=1) <= 5.0 + 1e-9)
    # Agent 1 (index 0) heads for the circle: its dodge (away from the circle's centre, -y)
    # survives although its target pulls it 500 m towards +y.
    assert u[0, 1] < 0.0


def test_sensed_pairs_brute_force_equals_kd_tree() -> None:
    rng = np.random.default_rng(3)
    world = rng.uniform(0, 200, size=(300, 2))
    alive = rng.random(300) > 0.1
    idx = np.arange(0, 300, 3)
    brute = sensed_pairs(world[idx[:10]], idx[:10], world[:300], alive, 25.0)
    tree = sensed_pairs(world[idx], idx, world, alive, 25.0)
    got_tree = {(int(idx[i]), int(j)) for i, j in zip(*tree, strict=True)}
    got_brute = {(int(idx[:10][i]), int(j)) for i, j in zip(*brute, strict=True)}
    assert got_brute == {pair for pair in got_tree if pair[0] in set(idx[:10].tolist())}
    d = np.linalg.norm(world[idx][:, None] - world[None], axis=2)
    expect = {(int(idx[i]), int(j)) for i, j in zip(*np.nonzero((d < 25.0) & alive[None]), strict=True)}
    expect = {(i, j) for i, j in expect if i != j}
    assert got_tree == expect


def test_rk4_step_of_a_leader_matches_the_closed_form_double_integrator() -> None:
    """No potentials, constant reference acceleration: the tracking error obeys
    e'' = -kp e - kv e' exactly; RK4 over one step equals the matrix exponential to O(dt^5)."""
    from scipy.linalg import expm

    law, nominal = _law("affine", kp_leader=2.0, kv_leader=3.0)
    p_star = nominal * 10.0
    v_star = np.tile([40.0, 5.0], (7, 1))
    a_star = np.tile([1.0, -0.5], (7, 1))
    p = p_star + np.array([3.0, -1.0])
    v = v_star + np.array([0.5, 0.25])
    world = WorldSample(p, v, np.zeros_like(p), np.ones(7, dtype=bool))
    ref = Reference(p_star, v_star, a_star, p.mean(0), v.mean(0), np.zeros(2), ())
    dt = 0.05
    res = step_agents(law, np.array([0]), world, ref, dt)
    M = np.array([[0.0, 1.0], [-2.0, -3.0]])
    e0 = np.array([[3.0, -1.0], [0.5, 0.25]])  # rows: position error, velocity error (x, y columns)
    e1 = expm(M * dt) @ e0
    p_ref = p_star[0] + v_star[0] * dt + 0.5 * a_star[0] * dt**2
    v_ref = v_star[0] + a_star[0] * dt
    np.testing.assert_allclose(res.p[0] - p_ref, e1[0], atol=1e-7)
    np.testing.assert_allclose(res.v[0] - v_ref, e1[1], atol=1e-6)


def test_speed_limits_of_eq_18_hold_after_every_step() -> None:
    law, nominal = _law("affine")
    law = dataclasses.replace(law, v_min=15.0, v_max=50.0, u_max=20.0)
    p = nominal * 10.0
    v = np.tile([16.0, 0.0], (7, 1))
    world = WorldSample(p, v, np.zeros_like(p), np.ones(7, dtype=bool))
    behind = p - [400.0, 0.0]  # target far behind: the law wants to brake hard
    ref = Reference(behind, v * 0, np.zeros_like(p), p.mean(0), v[0], np.zeros(2), ())
    res = step_agents(law, np.arange(7), world, ref, 0.5)
    speed = np.linalg.norm(res.v, axis=1)
    assert np.all(speed >= 15.0 - 1e-9) and np.all(speed <= 50.0 + 1e-9)


@pytest.mark.parametrize("method", ["proposed", "affine"])
def test_one_agent_at_a_time_equals_all_agents_at_once(method: str) -> None:
    """The node's view (one self agent) and the batch view (all agents) give the same step."""
    rng = np.random.default_rng(5)
    law, nominal = _law(method)
    p, v, a = _affine_state(nominal * 10.0, rng)
    p = p + rng.normal(size=p.shape) * 3.0
    world = WorldSample(p, v, a, np.ones(7, dtype=bool))
    ref = Reference(p, v, a, p.mean(0), v.mean(0), a.mean(0), (Circle(center=(p[2, 0] + 30, p[2, 1]), radius=4.0),))
    ff = rng.normal(size=p.shape)
    together = step_agents(law, np.arange(7), world, ref, 0.1, ff)
    for i in range(7):
        alone = step_agents(law, np.array([i]), world, ref, 0.1, ff[[i]])
        np.testing.assert_allclose(alone.p[0], together.p[i], rtol=0, atol=1e-9)
        np.testing.assert_allclose(alone.v[0], together.v[i], rtol=0, atol=1e-9)


@pytest.mark.parametrize("method", ["affine", "proposed"])
def test_along_track_envelope_clips_only_the_component_along_the_velocity(method: str) -> None:
    """D19: with limits.u_along the command's part along each agent's velocity lies in
    [brake, accelerate] and its perpendicular part equals the unconstrained command's; without
    it the law is unchanged (the same numbers)."""
    rng = np.random.default_rng(7)
    law, nominal = _law(method)
    p, v, a = _affine_state(nominal, rng)
    p = p + rng.normal(size=p.shape) * 20.0  # far off their targets: large commands every way
    world = WorldSample(p, v, a, np.ones(7, dtype=bool))
    ref = Reference(p - 10.0, v, a, p.mean(0), v.mean(0), a.mean(0), ())
    free, _ = accelerations(law, np.arange(7), p, v, world, ref, 0.0)
    boxed_law = dataclasses.replace(law, u_along=(-0.9, 0.45))
    boxed, _ = accelerations(boxed_law, np.arange(7), p, v, world, ref, 0.0)
    e = v / np.linalg.norm(v, axis=1, keepdims=True)
    along_free, along = np.einsum("ij,ij->i", free, e), np.einsum("ij,ij->i", boxed, e)
    assert np.any(np.abs(along_free) > 0.9)  # the envelope had something to clip
    np.testing.assert_allclose(along, np.clip(along_free, -0.9, 0.45), atol=1e-12)
    np.testing.assert_allclose(boxed - along[:, None] * e, free - along_free[:, None] * e, atol=1e-9)
    same, _ = accelerations(dataclasses.replace(law, u_along=None), np.arange(7), p, v, world, ref, 0.0)
    np.testing.assert_array_equal(same, free)


def _tracking_only(**gains) -> tuple[FormationLaw, np.ndarray]:
    """The proposed law with every term but the navigational feedback f^d switched off."""
    off = dict(lambda_ij=0.0, lambda_io=0.0, lambda_iv=0.0, c1=0.0, c_vl=0.0, k_damp=0.0)
    off.update(separation_horizon=0.0, steer_horizon=0.0)
    off.update(gains)
    return _law("proposed", **off)


def _as_leader(law: FormationLaw, index: int) -> FormationLaw:
    mask = law.leader_mask.copy()
    mask[index] = True
    return dataclasses.replace(law, leader_mask=mask)


def test_follower_recall_blends_towards_the_followers_own_affine_target() -> None:
    """follower_recall: Zhao's law where its rest point is the target, eq. 21 where it is far off."""
    rng = np.random.default_rng(5)
    law, nominal = _tracking_only(follower_recall=2.0)
    plain, _ = _tracking_only()
    p_star, v_star, a_star = _affine_state(nominal, rng)
    alive = np.ones(7, dtype=bool)
    ref = Reference(p_star, v_star, a_star, p_star.mean(0), v_star.mean(0), a_star.mean(0), ())
    followers = np.flatnonzero(~law.leader_mask)
    stress = np.asarray(law.stress)

    def rest(i: int, p: np.ndarray) -> np.ndarray:  # where Zhao's stress term of i vanishes
        return -(stress[i] @ p - stress[i, i] * p[i]) / stress[i, i]

    # In formation (followers off by up to a metre, their rest points within d_r of their
    # targets) the command is Zhao's, bit for bit.
    p = p_star + rng.uniform(-0.5, 0.5, size=p_star.shape)
    assert all(np.linalg.norm(rest(i, p) - p_star[i]) < 2.0 for i in followers)
    world = WorldSample(p, v_star, a_star, alive)
    u, _ = accelerations(law, followers, p[followers], v_star[followers], world, ref, 0.0)
    u0, _ = accelerations(plain, followers, p[followers], v_star[followers], world, ref, 0.0)
    np.testing.assert_array_equal(u, u0)
    # A leader 30 m off: the followers' rest points move away from their targets.
    p = p_star.copy()
    p[0] += [30.0, 0.0]
    world = WorldSample(p, v_star, a_star, alive)
    for i in followers:
        w = np.clip((np.linalg.norm(rest(i, p) - p_star[i]) - 2.0) / 2.0, 0.0, 1.0)
        zhao, _ = accelerations(plain, np.array([i]), p[[i]], v_star[[i]], world, ref, 0.0)
        nav, _ = accelerations(_as_leader(plain, i), np.array([i]), p[[i]], v_star[[i]], world, ref, 0.0)
        u, _ = accelerations(law, np.array([i]), p[[i]], v_star[[i]], world, ref, 0.0)
        np.testing.assert_allclose(u, zhao + w * (nav - zhao), atol=1e-9)
    assert any(np.linalg.norm(rest(i, p) - p_star[i]) > 4.0 for i in followers)  # some with w = 1


def test_recall_limit_bounds_the_position_error_of_eq_21() -> None:
    law, nominal = _tracking_only(recall_limit=10.0)
    g = law.gains
    rng = np.random.default_rng(6)
    p_star, v_star, a_star = _affine_state(nominal, rng)
    ref = Reference(p_star, v_star, a_star, p_star.mean(0), v_star.mean(0), a_star.mean(0), ())
    p = p_star.copy()
    p[1] += [60.0, -80.0]  # 100 m off: the feedback sees 10 m along the same direction
    p[2] += [3.0, 4.0]  # 5 m off: within the limit, eq. 21 as printed
    world = WorldSample(p, v_star, a_star, np.ones(7, dtype=bool))
    u, _ = accelerations(law, np.array([1, 2]), p[[1, 2]], v_star[[1, 2]], world, ref, 0.0)
    np.testing.assert_allclose(u[0], a_star[1] + g.kp_leader * np.array([-6.0, 8.0]), atol=1e-9)
    np.testing.assert_allclose(u[1], a_star[2] + g.kp_leader * np.array([-3.0, -4.0]), atol=1e-9)


def test_followers_need_the_affine_sample_only_with_follower_recall() -> None:
    law, _ = _law("proposed")
    recall, _ = _law("proposed", follower_recall=2.0)
    baseline, _ = _law("affine", follower_recall=2.0)
    leader, follower = int(np.flatnonzero(law.leader_mask)[0]), int(np.flatnonzero(~law.leader_mask)[0])
    assert needs_affine(law, leader) and needs_affine(recall, leader)
    assert not needs_affine(law, follower)
    assert needs_affine(recall, follower)
    assert not needs_affine(baseline, follower)  # the affine baseline is Zhao's law alone
