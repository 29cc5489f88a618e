"""The chain family (``planar-chain-N``, ``spatial-chain-N``): one arm at every n, loadable by
name everywhere a robot is taken, its springs and motors by the stated rule, each checked against
a second computation (Pinocchio's own model of the generated file, brute-force gravity, the
closed forms of a rod chain)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import flexjoint
from flexjoint import chains, cli, scenarios
from flexjoint.design import _reference_torque_ratio


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    """The family's URDFs go to a cache of this test's own."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))


@pytest.mark.parametrize("name,expected", [
    ("planar-chain-4", (4, "planar")), ("spatial-chain-64", (64, "spatial")), ("spatial-chain-1", (1, "spatial")),
    ("planar-chain-0", None), ("planar-chain-04", None), ("planar_chain_4", None), ("spatial-chain-", None),
    ("ur5", None), (4, None),
])
def test_family_names_parse(name, expected):
    assert chains.parse_family_name(name) == expected


@pytest.mark.parametrize("kind", chains.KINDS)
def test_a_family_name_loads_with_its_own_springs(kind, tmp_path):
    robot = flexjoint.load(f"{kind}-chain-5")
    p = chains.family_parameters(5, kind)
    assert robot.n == 5 and robot.name == f"{kind}-chain-5"
    np.testing.assert_array_equal(robot.K, p["stiffness"])
    np.testing.assert_array_equal(robot.J, p["motor_inertia"])
    np.testing.assert_array_equal(robot.B, p["motor_damping"])
    np.testing.assert_array_equal(scenarios.effort_limits(robot), p["effort"])
    path = chains.family_urdf_path(f"{kind}-chain-5")
    assert path.is_relative_to(tmp_path / "cache") and path.read_text() == chains.family_urdf(5, kind)


def test_a_stale_cached_urdf_is_rewritten():
    path = chains.family_urdf_path("planar-chain-3")
    path.write_text("<robot name='edited'/>")
    assert chains.family_urdf_path("planar-chain-3") == path
    assert path.read_text() == chains.family_urdf(3, "planar")
    assert flexjoint.load("planar-chain-3").n == 3


def test_an_unknown_name_lists_the_family():
    with pytest.raises(ValueError, match="planar-chain-N, spatial-chain-N"):
        flexjoint.load("planar-chain-0")


@pytest.mark.parametrize("n", [1, 2, 8, 64])
@pytest.mark.parametrize("kind", chains.KINDS)
def test_one_arm_at_every_n(kind, n):
    """Total mass and length are the family's whatever n (Pinocchio's model of the file)."""
    model = pin.buildModelFromXML(chains.family_urdf(n, kind))
    assert sum(model.inertias[j].mass for j in range(1, model.njoints)) == pytest.approx(chains.FAMILY_MASS, rel=1e-12)
    if kind == "planar":  # stretched along x at q = 0: the tip is the total length away
        data = model.createData()
        pin.forwardKinematics(model, data, np.zeros(n))
        tip = data.oMi[n].translation + np.array([chains.FAMILY_LENGTH / n, 0.0, 0.0])
        assert np.linalg.norm(tip) == pytest.approx(chains.FAMILY_LENGTH, rel=1e-12)


@pytest.mark.parametrize("n", [2, 8, 32])
def test_the_gravity_bound_is_the_stretched_planar_arm_and_bounds_the_spatial_one(n):
    bound = chains.family_gravity_bound(n)
    planar = flexjoint.load(f"planar-chain-{n}")
    # the planar arm at q = 0 is horizontal: every distal link perpendicular to gravity
    np.testing.assert_allclose(np.abs(planar.gravity(np.zeros(n))), bound, rtol=1e-12)
    spatial = flexjoint.load(f"spatial-chain-{n}")
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, (200, n))
    G = np.abs(np.array([spatial.gravity(qk) for qk in q]))
    assert np.all(G <= bound * (1 + 1e-12))


@pytest.mark.parametrize("n", [2, 16])
@pytest.mark.parametrize("kind", chains.KINDS)
def test_springs_and_motors_follow_the_rule(kind, n):
    robot = flexjoint.load(f"{kind}-chain-{n}")
    M = robot.mass_matrix(np.zeros(n))  # flexjoint's own path, not the generator's Pinocchio call
    c = 1.0 / np.diag(np.linalg.inv(M))
    np.testing.assert_allclose(robot.J, c, rtol=1e-10)
    by_gravity = chains.FAMILY_GRAVITY_MARGIN * chains.family_gravity_bound(n)
    # every joint's own spring–motor–link mode is the family's one ω_*, and the stiffest need
    # (gravity, or ω_s where gravity asks for less) decides it: one joint's spring sits on its bound
    w = np.sqrt(robot.K * (1 / c + 1 / robot.J))
    np.testing.assert_allclose(w, chains.family_mode(n, c), rtol=1e-10)
    assert np.all(robot.K >= by_gravity * (1 - 1e-12))
    assert np.isclose(w.min(), chains.FAMILY_MODE, rtol=1e-10) or np.any(np.isclose(robot.K, by_gravity, rtol=1e-10))
    np.testing.assert_allclose(robot.B, 0.1 * np.sqrt(robot.K * robot.J), rtol=1e-12)
    np.testing.assert_allclose(scenarios.effort_limits(robot), chains.FAMILY_EFFORT * robot.K, rtol=1e-10)
    # gravity's negative stiffness on a joint, |∂G_i/∂q_i|, is at most G_max,i per radian anywhere
    # (finite differences of flexjoint's G, a second computation): each spring is κ times stiffer
    h = 1e-6
    for qk in np.random.default_rng(1).uniform(-np.pi, np.pi, (20, n)):
        diag = [(robot.gravity(qk + h * e)[i] - robot.gravity(qk - h * e)[i]) / (2 * h) for i, e in enumerate(np.eye(n))]
        assert np.all(np.abs(diag) <= chains.family_gravity_bound(n) * (1 + 1e-6))


@pytest.mark.parametrize("n", [2, 8, 32, 64])
@pytest.mark.parametrize("kind", chains.KINDS)
def test_gravity_and_the_reference_need_less_than_the_limits(kind, n):
    robot = flexjoint.load(f"{kind}-chain-{n}")
    sc = scenarios.arm_scenario(robot)
    t = np.linspace(0.0, 10.0, 201)
    ratio = _reference_torque_ratio(robot, sc, t)  # exact flatness map, nominal parameters
    assert ratio < 0.5
    G = np.abs(np.array([robot.gravity(qk) for qk in sc.reference(t)]))
    assert (G / sc.torque_limits).max() <= 1.0 / (2 * chains.FAMILY_EFFORT * chains.FAMILY_GRAVITY_MARGIN) * (1 + 1e-9) \
        or (G / sc.torque_limits).max() < 0.2
    # the reference is one motion of the whole arm: the total bend amplitude does not grow with n
    assert np.sum(np.abs(sc.reference(t) - sc.reference(0.0)).max(axis=0)) < 3.5


def test_the_command_line_takes_a_family_name(tmp_path, capsys):
    assert cli.main(["info", "spatial-chain-6"]) == 0
    assert "spatial-chain-6" in capsys.readouterr().out
    out = tmp_path / "run"
    assert cli.main(["simulate", "--robot", "planar-chain-3", "--duration", "0.05", "--out", str(out)]) == 0
    assert "planar-chain-3" in capsys.readouterr().out and any(out.iterdir())


@pytest.mark.parametrize("n", [2, 8, 64])
@pytest.mark.parametrize("kind", chains.KINDS)
def test_the_elastic_modes_stay_in_one_band_around_the_family_mode(kind, n):
    """The documented band (:func:`chains.family_parameters`): over the workspace the arm's
    modes lie in 0.71–1.47 ω_* (planar) and 0.71–2.46 ω_* (spatial), whatever n."""
    from flexjoint.design import elastic_modes

    robot = flexjoint.load(f"{kind}-chain-{n}")
    w = chains.family_mode(n, robot.J)
    modes = elastic_modes(robot)
    top = 1.47 if kind == "planar" else 2.46
    assert 0.70 * w <= modes.lowest and modes.highest <= top * w * (1 + 1e-3), (modes.lowest / w, modes.highest / w)
