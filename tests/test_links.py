"""Link-side backends: Pinocchio vs. closed form, Ṁ − 2C skew-symmetry, mass scaling; the closed-form
formulas' one home (ClosedFormLinks) against their kernel and SymPy forms."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import flexjoint
from flexjoint.links import TABLE1_LINK_PARAMS, ClosedFormLinks, PinocchioLinks
from flexjoint.loading import TWO_LINK_URDF, load_links

EPS = np.finfo(float).eps


def random_states(rng: np.random.Generator, n: int, count: int, vmax: float = 3.0):
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, n), rng.uniform(-vmax, vmax, n), rng.uniform(-5.0, 5.0, n)


# ---------------------------------------------------------------------------------------------
# Pinocchio URDF two-link == closed-form physical two-link
# ---------------------------------------------------------------------------------------------


def test_urdf_two_link_matches_closed_form_at_100_random_states(two_link, two_link_cf, rng):
    """M, C, G (and ID, ABA, V) of models/two_link_fj.urdf on Pinocchio equal the closed form to 1e-12."""
    tol = 1e-12
    for q, v, a in random_states(rng, 2, 100):
        np.testing.assert_allclose(two_link.mass_matrix(q), two_link_cf.mass_matrix(q), rtol=0, atol=tol)
        np.testing.assert_allclose(two_link.coriolis_matrix(q, v), two_link_cf.coriolis_matrix(q, v), rtol=0, atol=tol)
        np.testing.assert_allclose(two_link.gravity(q), two_link_cf.gravity(q), rtol=0, atol=tol)
        np.testing.assert_allclose(
            two_link.inverse_dynamics(q, v, a), two_link_cf.inverse_dynamics(q, v, a), rtol=0, atol=1e-11
        )
        np.testing.assert_allclose(
            two_link.forward_dynamics(q, v, a), two_link_cf.forward_dynamics(q, v, a), rtol=0, atol=1e-10
        )
        assert two_link.links.potential_energy(q) == pytest.approx(two_link_cf.links.potential_energy(q), abs=tol)


def test_urdf_two_link_matches_closed_form_with_mass_scale(two_link, two_link_cf, rng):
    """The per-body mass scale means the same thing in both backends: m1 → s1 m1, m2 → s2 m2."""
    for q, v, a in random_states(rng, 2, 20):
        s = rng.uniform(0.5, 1.5, 2)
        np.testing.assert_allclose(two_link.mass_matrix(q, s), two_link_cf.mass_matrix(q, s), rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            two_link.coriolis_matrix(q, v, s), two_link_cf.coriolis_matrix(q, v, s), rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(two_link.gravity(q, s), two_link_cf.gravity(q, s), rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            two_link.inverse_dynamics(q, v, a, s), two_link_cf.inverse_dynamics(q, v, a, s), rtol=0, atol=1e-11
        )


def test_two_link_at_rest_horizontal():
    """q = 0 is horizontal: G1 = (m1+m2) g l1 + m2 g l2 = 78.4 N·m; ABA with the zero point-mass inertias works."""
    links = flexjoint.load().links
    np.testing.assert_allclose(links.gravity(np.zeros(2)), [78.4, 29.4], rtol=0, atol=1e-12)
    np.testing.assert_allclose(links.mass_matrix(np.zeros(2)), [[14.0, 6.0], [6.0, 3.0]], rtol=0, atol=1e-12)
    # free fall from rest: q̈ = −M⁻¹ G = (−9.8, 9.8) (the outer mass falls straight down at first)
    np.testing.assert_allclose(links.forward_dynamics(np.zeros(2), np.zeros(2), np.zeros(2)), [-9.8, 9.8], atol=1e-12)
    # a positive angle raises the arm: gravity torque on joint 1 falls to 0 at q1 = π/2
    np.testing.assert_allclose(links.gravity(np.array([np.pi / 2, 0.0])), [0.0, 0.0], atol=1e-12)


def test_urdf_extension_is_ignored_by_pinocchio():
    """The <flexjoint:...> elements leave Pinocchio's model untouched: 2 joints, point masses at the tips."""
    model = pin.buildModelFromUrdf(str(TWO_LINK_URDF))
    assert (model.nq, model.nv, model.njoints) == (2, 2, 3)
    assert list(model.names) == ["universe", "joint1", "joint2"]
    for j, (m, l) in enumerate([(2.0, 1.0), (3.0, 1.0)], start=1):
        assert model.inertias[j].mass == m
        np.testing.assert_array_equal(model.inertias[j].lever, [l, 0.0, 0.0])
        np.testing.assert_array_equal(model.inertias[j].inertia, np.zeros((3, 3)))
    # ... and flexjoint reads them: Table 1 spring–motor values, g = 9.8
    robot = flexjoint.load(str(TWO_LINK_URDF))
    np.testing.assert_array_equal(robot.K, [100.0, 100.0])
    np.testing.assert_array_equal(robot.J, [1.0, 1.0])
    np.testing.assert_array_equal(robot.B, [0.9, 0.9])
    np.testing.assert_array_equal(robot.links.model.gravity.linear, [0.0, 0.0, -9.8])


# ---------------------------------------------------------------------------------------------
# the printed plant
# ---------------------------------------------------------------------------------------------


def test_printed_plant_is_the_printed_formulas(printed, rng):
    """M, C, G of "paper-printed" are the paper's Section 4 formulas verbatim (docs/MODEL.md; Table 1:
    m1=2, m2=3, l1=l2=1, g=9.8)."""
    for q, v, _ in random_states(rng, 2, 20):
        c12 = np.cos(q[0] - q[1])
        np.testing.assert_allclose(printed.mass_matrix(q), [[5.0, 2.0 * c12], [2.0 * c12, 3.0]], atol=1e-15)
        s = 3.0 * np.sin(q[1] - q[0])
        np.testing.assert_allclose(printed.coriolis_matrix(q, v), [[0, -s * v[1]], [-s * v[0], 0]], atol=1e-15)
        np.testing.assert_allclose(printed.gravity(q), [-5.0, -3.0 * 9.8 * np.sin(q[1])], atol=1e-15)
        # det M = 15 − 4 cos²(q1 − q2) > 0: simulable
        assert np.linalg.det(printed.mass_matrix(q)) == pytest.approx(15.0 - 4.0 * c12**2)


def test_closed_form_potential_is_the_gravity_gradient(two_link_cf, printed, rng):
    h = 1e-6
    for robot in (two_link_cf, printed):
        for q, _, _ in random_states(rng, 2, 10):
            grad = [
                (robot.links.potential_energy(q + h * e) - robot.links.potential_energy(q - h * e)) / (2 * h)
                for e in np.eye(2)
            ]
            np.testing.assert_allclose(grad, robot.gravity(q), atol=1e-7)


# ---------------------------------------------------------------------------------------------
# Ṁ − 2C skew-symmetric
# ---------------------------------------------------------------------------------------------


def _mdot_central(robot, q, v, h):
    """Ṁ = dM/dt along q̇ by central differences (revolute joints: nq == nv, q + h v is valid)."""
    return (robot.mass_matrix(q + h * v) - robot.mass_matrix(q - h * v)) / (2.0 * h)


@pytest.mark.parametrize("robot_fixture", ["ur5", "panda", "two_link", "two_link_cf"])
def test_mdot_minus_2c_is_skew(robot_fixture, request, rng):
    """(Ṁ − 2C) + (Ṁ − 2C)ᵀ = 0. Ṁ by central differences with h = 1e-6: truncation h²/6 |M'''| ≈ 1e-13,
    round-off ε |M| / h ≈ 1e-10 |M|, so the tolerance is 1e-8 (1 + |M|)."""
    robot = request.getfixturevalue(robot_fixture)
    h = 1e-6
    worst, worst_c = 0.0, 0.0
    for q, v, _ in random_states(rng, robot.n, 20, vmax=2.0):
        M = robot.mass_matrix(q)
        N = _mdot_central(robot, q, v, h) - 2.0 * robot.coriolis_matrix(q, v)
        tol = 1e-8 * (1.0 + np.abs(M).max())
        asym = np.abs(N + N.T).max()
        assert asym < tol, f"{robot.name}: |N + Nᵀ| = {asym:.3e} > {tol:.1e}"
        worst = max(worst, asym / tol)
        # the check can fail: Ṁ − C (C counted once) is far from skew
        N1 = _mdot_central(robot, q, v, h) - robot.coriolis_matrix(q, v)
        worst_c = max(worst_c, np.abs(N1 + N1.T).max() / tol)
    assert worst_c > 1e3 * max(worst, 1e-3)


@pytest.mark.parametrize("robot_fixture", ["ur5", "panda"])
def test_coriolis_times_v_is_rnea_minus_gravity(robot_fixture, request, rng):
    """C(q, v) v from computeCoriolisMatrix equals RNEA(q, v, 0) − G(q) (an independent route)."""
    robot = request.getfixturevalue(robot_fixture)
    for q, v, _ in random_states(rng, robot.n, 20):
        cv = robot.coriolis_matrix(q, v) @ v
        np.testing.assert_allclose(cv, robot.inverse_dynamics(q, v, np.zeros(robot.n)) - robot.gravity(q), atol=1e-10)


# ---------------------------------------------------------------------------------------------
# M, ID, FD consistency and mass scaling
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("robot_fixture", ["ur5", "panda", "two_link", "two_link_cf", "printed"])
def test_mass_matrix_id_fd_consistent(robot_fixture, request, rng):
    """M symmetric positive definite, M columns = ID(q, 0, e_i) − G, FD inverts ID."""
    robot = request.getfixturevalue(robot_fixture)
    n = robot.n
    for q, v, a in random_states(rng, n, 10):
        M = robot.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        G = robot.gravity(q)
        cols = np.column_stack([robot.inverse_dynamics(q, np.zeros(n), e) - G for e in np.eye(n)])
        np.testing.assert_allclose(cols, M, atol=1e-10 * (1 + np.abs(M).max()))
        tau = robot.inverse_dynamics(q, v, a)
        # ABA inverts ID to rounding amplified by κ(M) on the size of a = M⁻¹(τ − Cv − G), whose
        # terms are |M⁻¹|(|τ| + |Cv + G|), with 2n rounding steps per entry: bound 2n ε κ scale.
        # Measured: err/(ε κ scale) ≤ 0.65 (two-link), 0.005 (ur5), 0.004 (panda); errors ≤ 5e-14.
        scale = (np.abs(np.linalg.inv(M)) @ (np.abs(tau) + np.abs(robot.inverse_dynamics(q, v, np.zeros(n))))).max()
        err = np.abs(robot.forward_dynamics(q, v, tau) - a).max()
        assert err <= 2 * n * EPS * np.linalg.cond(M) * scale, err
        rebuilt = M @ a + robot.coriolis_matrix(q, v) @ v + G
        np.testing.assert_allclose(tau, rebuilt, atol=1e-10 * (1 + np.abs(tau).max()))


@pytest.mark.parametrize("robot_fixture", ["ur5", "panda", "two_link_cf"])
def test_inverse_dynamics_is_linear_in_mass_scale(robot_fixture, request, rng):
    """ID(s) = ID(1) + Σ_i (s_i − 1) (ID(1 + e_i) − ID(1)): mass and rotational inertia scale together."""
    robot = request.getfixturevalue(robot_fixture)
    nb = robot.links.n_bodies
    q, v, a = next(random_states(rng, robot.n, 1))
    base = robot.inverse_dynamics(q, v, a)
    parts = [robot.inverse_dynamics(q, v, a, np.ones(nb) + e) - base for e in np.eye(nb)]
    s = rng.uniform(0.5, 1.5, nb)
    expected = base + sum((si - 1.0) * p for si, p in zip(s, parts))
    np.testing.assert_allclose(robot.inverse_dynamics(q, v, a, s), expected, atol=1e-10 * (1 + np.abs(base).max()))
    # gravity scales body by body too, and the nominal model is untouched afterwards
    np.testing.assert_allclose(robot.inverse_dynamics(q, v, a), base, rtol=0, atol=0)
    np.testing.assert_allclose(robot.gravity(q, 2.0 * np.ones(nb)), 2.0 * robot.gravity(q), rtol=1e-13, atol=1e-12)


def test_mass_scale_never_mutates_the_nominal_model(ur5, rng):
    model = ur5.links.model
    before = [(model.inertias[j].mass, model.inertias[j].inertia.copy()) for j in range(model.njoints)]
    q = rng.uniform(-1, 1, 6)
    M_nom = ur5.mass_matrix(q)
    s = np.linspace(0.8, 1.2, 6)
    M_s = ur5.mass_matrix(q, s)
    assert not np.allclose(M_s, M_nom)
    np.testing.assert_array_equal(ur5.mass_matrix(q), M_nom)
    np.testing.assert_array_equal(ur5.mass_matrix(q, s), M_s)  # cached scaled model reused
    for j in range(model.njoints):
        assert model.inertias[j].mass == before[j][0]
        np.testing.assert_array_equal(model.inertias[j].inertia, before[j][1])
    np.testing.assert_array_equal(ur5.links.body_masses, [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])


def test_panda_lock_merges_fingers_into_the_hand(panda, panda_fingers):
    """Locking the fingers keeps 7 joints; the hand and finger masses ride on joint 7's body."""
    full = pin.buildModelFromUrdf(str(load_links("panda", lock=panda_fingers).urdf_path))
    assert panda.n == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    total_full = sum(full.inertias[j].mass for j in range(1, full.njoints))
    assert panda.links.body_masses.sum() == pytest.approx(total_full, rel=1e-12)


def test_closed_form_links_direct_construction():
    links = ClosedFormLinks("two-link-physical", TABLE1_LINK_PARAMS)
    assert (links.n, links.n_bodies, links.kind) == (2, 2, "two-link-physical")
    np.testing.assert_array_equal(links.body_masses, [2.0, 3.0])
    with pytest.raises(ValueError):
        links.body_masses[0] = 1.0


def test_pinocchio_links_from_model_copies_it():
    model = pin.buildModelFromUrdf(str(TWO_LINK_URDF))
    links = PinocchioLinks(model)
    model.inertias[1] = pin.Inertia.Zero()
    assert links.model.inertias[1].mass == 2.0
    assert links.n == 2 and links.joint_names == ("joint1", "joint2")


def test_erd_arms_load_with_a_fixed_base(erd_spring):
    for name in ("ur5", "ur10", "z1", "xarm7"):
        links = load_links(name)
        assert links.model.nq == links.model.nv == links.n
        assert all(links.model.joints[j].shortname() != "JointModelFreeFlyer" for j in range(1, links.model.njoints))
    # so100's own loader adds a free-flyer; flexjoint builds it fixed-base from its URDF
    so100 = flexjoint.load("so100", **erd_spring)
    assert so100.n == 6


# ---------------------------------------------------------------------------------------------
# the closed-form formulas: one home (ClosedFormLinks), the kernel and SymPy forms checked against it
# ---------------------------------------------------------------------------------------------

#: A second parameter set, so no coincidence of Table 1's values (l1 = l2, m2 = 1.5 m1) hides a
#: swapped symbol.
OTHER_PARAMS = {"m1": 1.3, "m2": 0.7, "l1": 0.6, "l2": 0.45, "g": 9.81}


@pytest.mark.parametrize("kind", ["paper-printed", "two-link-physical"])
@pytest.mark.parametrize("params", [dict(TABLE1_LINK_PARAMS), OTHER_PARAMS])
def test_kernel_closed_forms_match_the_closed_form_backend(kind, params, rng):
    """``_kernels`` (CRBA and RNEA on a packed closed-form model) against ``ClosedFormLinks``.

    Both evaluate the same few products in another order, so they agree to a few ulps of the
    largest term: rtol 1e-12 with atol 1e-12 × the largest entry (|M|, |G| ≤ ~100 here)."""
    K = pytest.importorskip("flexjoint._kernels")
    owner = ClosedFormLinks(kind, params)
    km = K.closed_form_model(kind, params)
    for q, v, a in random_states(rng, 2, 20):
        s = rng.uniform(0.5, 1.5, 2)
        M = owner.mass_matrix(q, s)
        G = owner.gravity(q, s)
        Cv = owner.coriolis_matrix(q, v, s) @ v
        scale = max(np.abs(M).max(), np.abs(G).max(), np.abs(Cv).max())
        tol = dict(rtol=1e-12, atol=1e-12 * scale)
        np.testing.assert_allclose(K.crba(km, q, s), M, **tol)
        # grav passed (not defaulted): an omitted argument is another numba type, a second RNEA
        np.testing.assert_allclose(K.rnea(km, q, np.zeros(2), np.zeros(2), s, True), G, **tol)
        np.testing.assert_allclose(K.rnea(km, q, v, np.zeros(2), s, True), Cv + G, **tol)
        np.testing.assert_allclose(K.rnea(km, q, v, a, s, True), owner.inverse_dynamics(q, v, a, s), **tol)


def _retyped(kind, p, q, v, s):
    """The closed forms re-typed here from the paper (printed) and from the tip-point-mass
    Lagrangian (physical), independent of ``flexjoint.links.closed_form_*``: M, C, G with mass
    scales s on m1, m2."""
    m1, m2, l1, l2, g = p["m1"] * s[0], p["m2"] * s[1], p["l1"], p["l2"], p["g"]
    q1, q2 = q
    if kind == "paper-printed":
        c = np.cos(q1 - q2)
        M = np.array([[(m1 + m2) * l1**2, m1 * l1 * l2 * c], [m1 * l1 * l2 * c, m2 * l2**2]])
        w = m2 * l1 * l2 * np.sin(q2 - q1)
        C = np.array([[0.0, -w * v[1]], [-w * v[0], 0.0]])
        G = np.array([-(m1 + m2) * l1**2, -m2 * l2 * g * np.sin(q2)])
        return M, C, G
    c2, s2 = np.cos(q2), np.sin(q2)
    M = np.array([[m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2), m2 * (l2**2 + l1 * l2 * c2)],
                  [m2 * (l2**2 + l1 * l2 * c2), m2 * l2**2]])
    h = -m2 * l1 * l2 * s2
    C = np.array([[h * v[1], h * (v[0] + v[1])], [-h * v[0], 0.0]])
    G = np.array([(m1 + m2) * g * l1 * np.cos(q1) + m2 * g * l2 * np.cos(q1 + q2),
                  m2 * g * l2 * np.cos(q1 + q2)])
    return M, C, G


@pytest.mark.parametrize("kind", ["paper-printed", "two-link-physical"])
@pytest.mark.parametrize("params", [dict(TABLE1_LINK_PARAMS), OTHER_PARAMS])
def test_closed_forms_equal_the_formulas_retyped(kind, params, rng):
    """``ClosedFormLinks`` and ``flexjoint.symbolic.link_dynamics`` (SymPy, lambdified) against
    the formulas re-typed in this file (not the package's ``closed_form_*``, which both call):
    the same few products in another order, so equal to a few ulps of the largest entry
    (4 ε × the largest |M|, |C|, |G|; entries of order 1–100)."""
    from flexjoint import symbolic

    owner = ClosedFormLinks(kind, params)
    f = symbolic.link_dynamics(kind, params=params).numeric()
    for q, v, _ in random_states(rng, 2, 10):
        s = rng.uniform(0.5, 1.5, 2)
        ref = _retyped(kind, params, q, v, s)
        got = (owner.mass_matrix(q, s), owner.coriolis_matrix(q, v, s), owner.gravity(q, s))
        for name, a, b, r in zip("MCG", got, f(q, v, s), ref):
            tol = 4 * EPS * max(1.0, np.abs(r).max())
            assert np.abs(np.asarray(a, float) - r).max() <= tol, (name, "backend")
            assert np.abs(np.asarray(b, float) - r).max() <= tol, (name, "sympy")


def test_mass_scale_of_a_point_mass_link(rng):
    """icub_reduced merges fixed links into a body with a mass and no rotational inertia, stored by
    Pinocchio with eigenvalues −5e-20: scaling it (the arm scenario's ±10 % masses) used to raise
    Pinocchio's "3d inertia should be positive"; M is linear in a uniform mass scale."""
    links = load_links("icub_reduced")
    point = [j for j in range(1, links.model.njoints)
             if links.model.inertias[j].mass > 0 and np.linalg.eigvalsh(links.model.inertias[j].inertia).min() < 0]
    assert point, "the fixture lost its point-mass body"
    q = pin.neutral(links.model) + 0.1 * rng.standard_normal(links.model.nq)
    M = links.mass_matrix(q)
    for f in (0.9, 1.1):
        np.testing.assert_allclose(links.mass_matrix(q, np.full(links.n_bodies, f)), f * M, rtol=0,
                                   atol=1e-14 * np.abs(M).max())
