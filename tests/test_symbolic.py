"""flexjoint.symbolic: symbolic M, C, G and the flatness map against independent computations.

Oracles: Pinocchio's crba / computeCoriolisMatrix / computeGeneralizedGravity / rnea, finite
differences in time of Pinocchio's rnea along analytic trajectories (4th-order central stencils,
tolerances from the step), the closed-form formulas re-typed here, the paper's appendix re-derived
here with ``q_i(t)`` as SymPy functions of t, and the lead's numeric ``flexjoint.flatness.forward``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import sympy as sp
from urdf_fixtures import SPATIAL_3DOF_URDF, spatial_3dof_model, spatial_3dof_urdf, tree_3dof_model

import flexjoint
from flexjoint import symbolic

EPS = np.finfo(float).eps

# ------------------------------------------------------------------------------------------------
# helpers


def _pin_mcg(model, q, v, mass_scale=None):
    if mass_scale is not None:
        model = model.copy()
        for j in range(1, model.njoints):
            I = model.inertias[j]
            model.inertias[j] = pin.Inertia(I.mass * mass_scale[j - 1], I.lever, I.inertia * mass_scale[j - 1])
    d = model.createData()
    M = pin.crba(model, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    return M, pin.computeCoriolisMatrix(model, d, q, v).copy(), pin.computeGeneralizedGravity(model, d, q).copy()


class Sinusoids:
    """``x_i(t) = c_i + Σ_k a_ik sin(ω_k t + φ_ik)`` with exact derivatives (derivative-form jets)."""

    def __init__(self, rng, n, amplitude, omegas=(0.7, 1.3, 2.1), offset=None):
        self.w = np.asarray(omegas)
        self.a = np.asarray(amplitude, float)[:, None] * rng.uniform(0.3, 1.0, size=(n, len(omegas)))
        self.phi = rng.uniform(0, 2 * np.pi, size=(n, len(omegas)))
        self.c = np.zeros(n) if offset is None else np.asarray(offset, float)

    def jets(self, t, order):
        out = np.array([(self.a * self.w**k * np.sin(self.w * t + self.phi + k * np.pi / 2)).sum(axis=1)
                        for k in range(order + 1)])
        out[0] += self.c
        return out


def d1_fd(f, t, h):
    """4th-order central first derivative and its roundoff/truncation weights."""
    return (f(t - 2 * h) - 8 * f(t - h) + 8 * f(t + h) - f(t + 2 * h)) / (12 * h)


def d2_fd(f, t, h):
    return (-f(t - 2 * h) + 16 * f(t - h) - 30 * f(t) + 16 * f(t + h) - f(t + 2 * h)) / (12 * h * h)


def fd_tolerance(f, t, h, order, safety=10.0):
    """Error bound of the 4th-order central stencil of derivative ``order`` (1 or 2) at step h:
    truncation ``h⁴/30 |f⁽⁵⁾|`` (order 1) or ``h⁴/90 |f⁽⁶⁾|`` (order 2), the derivative bound
    estimated by a coarse 7-point stencil (step 0.05), plus roundoff ``1.5 eps|f|/h`` or
    ``5.33 eps|f|/h²``; times ``safety``."""
    H = 0.05
    v = [f(t + k * H) for k in range(-3, 4)]
    fmax = np.max(np.abs(v), axis=0)
    if order == 1:
        D = np.abs(-v[0] + 4 * v[1] - 5 * v[2] + 5 * v[4] - 4 * v[5] + v[6]) / (2 * H**5)
        return safety * (h**4 / 30 * (D + 1.0) + 1.5 * EPS * fmax / h)
    D = np.abs(v[0] - 6 * v[1] + 15 * v[2] - 20 * v[3] + 15 * v[4] - 6 * v[5] + v[6]) / H**6
    return safety * (h**4 / 90 * (D + 1.0) + 5.33 * EPS * fmax / h**2)


K3 = np.array([120.0, 90.0, 300.0])
J3 = np.array([0.8, 1.1, 0.5])
B3 = np.array([0.9, 0.7, 1.2])


@pytest.fixture(scope="module")
def spatial():
    return spatial_3dof_model()


@pytest.fixture(scope="module")
def spatial_flat(spatial):
    return symbolic.derive(spatial, stiffness=K3, motor_inertia=J3, motor_damping=B3)


@pytest.fixture(scope="module")
def spatial_flat_tv(spatial):
    return symbolic.derive(spatial, time_varying=True, stiffness=K3, motor_inertia=J3, motor_damping=B3)


# ------------------------------------------------------------------------------------------------
# the test chain itself


def test_spatial_chain_is_spatial_and_physical(tmp_path, spatial):
    kinds = [spatial.joints[j].shortname() for j in range(1, spatial.njoints)]
    assert kinds == ["JointModelRZ", "JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"]
    axes = [np.array([0, 0, 1.0]), spatial.joints[2].extract().axis, spatial.joints[3].extract().axis]
    assert all(abs(abs(axes[i] @ axes[j]) - 1) > 0.1 for i in range(3) for j in range(i))
    for j in range(1, spatial.njoints):
        ev = np.linalg.eigvalsh(spatial.inertias[j].inertia)
        assert ev.min() > 0 and ev.sum() - 2 * ev.max() > 0  # positive, triangle inequality
    path = spatial_3dof_urdf(tmp_path)
    assert pin.buildModelFromUrdf(path).nq == 3 and open(path).read() == SPATIAL_3DOF_URDF


# ------------------------------------------------------------------------------------------------
# M, C, G against Pinocchio


def _check_links(model, rng, trials=5, tol=1e-12, mass_scale=False):
    L = symbolic.link_dynamics(model)
    f = L.numeric()
    n = model.nv
    for _ in range(trials):
        q = rng.uniform(-2, 2, n)
        v = rng.normal(size=n)
        s = rng.uniform(0.5, 1.5, model.njoints - 1) if mass_scale else None
        Ms, Cs, Gs = f(q, v, s)
        M, C, G = _pin_mcg(model, q, v, s)
        scale = max(1.0, np.abs(M).max())
        assert np.abs(Ms - M).max() <= tol * scale
        assert np.abs(Cs - C).max() <= tol * max(1.0, np.abs(C).max())
        assert np.abs(Gs - G).max() <= tol * max(1.0, np.abs(G).max())
        assert np.array_equal(Ms, Ms.T)
    return L


def test_links_match_pinocchio_spatial(spatial, rng):
    L = _check_links(spatial, rng, mass_scale=True)
    assert (L.n, L.n_bodies, L.kind) == (3, 3, "pinocchio")


def test_links_match_pinocchio_tree(rng):
    _check_links(tree_3dof_model(), rng, mass_scale=True)


def test_links_match_pinocchio_ur5(rng):
    import example_robot_data as erd

    full = erd.load("ur5").model
    first3 = pin.buildReducedModel(full, [4, 5, 6], pin.neutral(full))
    _check_links(first3, rng)
    _check_links(full, rng, trials=2)


@pytest.mark.slow  # expands the symbolic links of a spatial arm: ≈ 7 s
def test_links_expanded_equal_compact(spatial, rng):
    L = symbolic.link_dynamics(spatial)
    q, v = rng.normal(size=3), rng.normal(size=3)
    rep = {**dict(zip(L.q, q)), **dict(zip(L.qd, v)), **{s: 1 for s in L.s}}
    M, C, G = _pin_mcg(spatial, q, v)
    assert np.allclose(np.array(L.M.xreplace(rep).evalf(), float), M, atol=1e-12)
    C01 = L.program.expand(L.Cw[0, 1]).xreplace(rep).evalf()  # one entry: full C expansion is slow
    assert abs(float(C01) - C[0, 1]) <= 1e-12
    assert np.allclose(np.array(L.G.xreplace(rep).evalf(), float).ravel(), G, atol=1e-12)
    Mt, _, _ = L.as_functions_of_t()
    assert any(isinstance(a, sp.core.function.AppliedUndef) for a in Mt.atoms(sp.Function))


# ------------------------------------------------------------------------------------------------
# θ, θ̇, θ̈, τ against finite differences of Pinocchio's rnea in time


@pytest.mark.slow  # 4.5 s
def test_flatness_matches_finite_differences_of_rnea(spatial, spatial_flat, rng):
    n = 3
    traj = Sinusoids(rng, n, amplitude=[0.8, 0.8, 0.06])
    dist = Sinusoids(rng, n, amplitude=[1.5, 1.0, 2.0], omegas=(0.9,))
    d2 = rng.normal(size=n)
    data = spatial.createData()

    def theta_pin(t):
        qj = traj.jets(t, 2)
        return qj[0] + (pin.rnea(spatial, data, qj[0], qj[1], qj[2]) - dist.jets(t, 0)[0]) / K3

    h = 2e-3
    for t in (0.3, 1.7, 4.2):
        out = spatial_flat.evaluate(traj.jets(t, 4), dist.jets(t, 2), d2)
        assert np.allclose(out.theta, theta_pin(t), rtol=0, atol=1e-13 * max(1, np.abs(out.theta).max()))
        dth = d1_fd(theta_pin, t, h)
        ddth = d2_fd(theta_pin, t, h)
        tol1 = fd_tolerance(theta_pin, t, h, 1)
        tol2 = fd_tolerance(theta_pin, t, h, 2)
        assert np.all(tol1 < 1e-6) and np.all(tol2 < 1e-5)  # the test can fail
        assert np.all(np.abs(out.dtheta - dth) <= tol1)
        assert np.all(np.abs(out.ddtheta - ddth) <= tol2)
        tau_fd = J3 * ddth + B3 * dth + K3 * (theta_pin(t) - traj.jets(t, 0)[0]) - d2
        assert np.all(np.abs(out.tau - tau_fd) <= J3 * tol2 + B3 * tol1 + 1e-12 * np.abs(tau_fd).max())


def test_gamma_is_tau_without_snap(spatial_flat, tmp_path, rng):
    """Γ = τ − J K⁻¹ M q⁗ (free of q⁗) against independent computations: the numeric jet-RNEA
    map's Γ and τ at the same jets, and Pinocchio's CRBA for M (the symbolic τ is *built* as
    Γ + J K⁻¹ M q⁗, so comparing it with its own Γ would hold by construction). Bounds: RNEA-type
    sums, no solve: 64 ε × the largest entry (measured 1.7e-15 relative for Γ and τ, 9e-16
    for M)."""
    from flexjoint import flatness

    robot = flexjoint.load(spatial_3dof_urdf(tmp_path), stiffness=K3, motor_inertia=J3,
                           motor_damping=B3)
    jets = rng.normal(size=(8, 5, 3))
    a = spatial_flat.evaluate(jets)
    num = flatness.forward(robot, jets)
    for key in ("gamma", "tau"):
        x, y = getattr(a, key), getattr(num, key)
        assert np.abs(x - y).max() <= 64 * EPS * np.abs(y).max(), key
    M = np.array([robot.mass_matrix(q) for q in jets[:, 0]])
    assert np.abs(a.mass_matrix - M).max() <= 64 * EPS * np.abs(M).max()
    # the snap enters τ only through J K⁻¹ M q⁗: Γ of other snaps is the same
    b = spatial_flat.evaluate(np.concatenate([jets[:, :4], rng.normal(size=(8, 1, 3))], axis=1))
    np.testing.assert_array_equal(a.gamma, b.gamma)
    P = spatial_flat.program
    assert not P.depends(sp.Add(*spatial_flat.gammaw), frozenset(spatial_flat.symbols.q4))
    assert P.depends(sp.Add(*spatial_flat.tauw), frozenset(spatial_flat.symbols.q4))


def test_batch_evaluation_matches_single(spatial_flat, rng):
    jets = rng.normal(size=(4, 5, 3))
    d1 = rng.normal(size=(4, 3, 3))
    batch = spatial_flat.evaluate(jets, d1, np.ones(3))
    for i in range(4):
        one = spatial_flat.evaluate(jets[i], d1[i], np.ones(3))
        for name in ("theta", "dtheta", "ddtheta", "tau", "gamma", "xi"):
            assert np.allclose(getattr(batch, name)[i], getattr(one, name), rtol=1e-14, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# closed forms and the appendix


def _closed_form_reference(kind, p, q, v, s=(1.0, 1.0)):
    m1, m2 = p["m1"] * s[0], p["m2"] * s[1]
    l1, l2, g = p["l1"], p["l2"], p["g"]
    if kind == "paper-printed":
        m12 = m1 * l1 * l2 * np.cos(q[0] - q[1])
        M = np.array([[(m1 + m2) * l1**2, m12], [m12, m2 * l2**2]])
        c = m2 * l1 * l2 * np.sin(q[1] - q[0])
        C = c * np.array([[0, -v[1]], [-v[0], 0]])
        G = np.array([-(m1 + m2) * l1**2, -m2 * l2 * g * np.sin(q[1])])
    else:
        c2 = np.cos(q[1])
        M = np.array([[m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2), m2 * (l2**2 + l1 * l2 * c2)],
                      [m2 * (l2**2 + l1 * l2 * c2), m2 * l2**2]])
        h = -m2 * l1 * l2 * np.sin(q[1])
        C = np.array([[h * v[1], h * (v[0] + v[1])], [-h * v[0], 0]])
        G = np.array([(m1 + m2) * g * l1 * np.cos(q[0]) + m2 * g * l2 * np.cos(q[0] + q[1]),
                      m2 * g * l2 * np.cos(q[0] + q[1])])
    return M, C, G


PARAMS = {"m1": 2.0, "m2": 3.0, "l1": 1.0, "l2": 1.0, "g": 9.8}
PARAMS_B = {"m1": 1.3, "m2": 0.7, "l1": 0.6, "l2": 0.45, "g": 9.81}


@pytest.mark.parametrize("kind", ["paper-printed", "two-link-physical"])
@pytest.mark.parametrize("params", [PARAMS, PARAMS_B])
def test_closed_form_links(kind, params, rng):
    L = symbolic.link_dynamics(kind, params=params)
    f = L.numeric()
    for _ in range(5):
        q, v, s = rng.uniform(-3, 3, 2), rng.normal(size=2), rng.uniform(0.5, 1.5, 2)
        for got, ref in zip(f(q, v, s), _closed_form_reference(kind, params, q, v, s)):
            assert np.allclose(got, ref, rtol=1e-14, atol=1e-13)


def test_two_link_physical_is_lagrangian():
    """Its printed C is the Christoffel matrix of its M and G = ∂V/∂q (V of tip point masses)."""
    L = symbolic.link_dynamics("two-link-physical", symbolic_params=True)
    m1, m2, l1, l2, g = L.link_params
    q, qd = L.q, L.qd
    n = 2
    C = sp.Matrix(n, n, lambda i, j: sum(
        sp.Rational(1, 2) * (L.M[i, j].diff(q[k]) + L.M[i, k].diff(q[j]) - L.M[j, k].diff(q[i])) * qd[k]
        for k in range(n)))
    s1, s2 = L.s
    V = (s1 * m1 + s2 * m2) * g * l1 * sp.sin(q[0]) + s2 * m2 * g * l2 * sp.sin(q[0] + q[1])
    assert sp.simplify(C - L.C) == sp.zeros(2, 2)
    assert sp.simplify(sp.Matrix([V.diff(x) for x in q]) - L.G) == sp.zeros(2, 1)


def _appendix_reference(kind, params, Kv, Jv, Bv, jets, d1j, d2):
    """The paper's Appendix (its first, uncollected form, with J/K·(... + K q̈ ...)), derived here
    independently with q_i(t) SymPy functions of t and evaluated at the jets."""
    t = sp.Symbol("t")
    qf = [sp.Function(f"q{i}")(t) for i in (1, 2)]
    df = [sp.Function(f"d{i}")(t) for i in (1, 2)]
    m1, m2, l1, l2, g = (sp.Float(params[k]) for k in ("m1", "m2", "l1", "l2", "g"))
    q1, q2 = qf
    v1, v2 = (x.diff(t) for x in qf)
    if kind == "paper-printed":
        m12 = m1 * l1 * l2 * sp.cos(q1 - q2)
        M = sp.Matrix([[(m1 + m2) * l1**2, m12], [m12, m2 * l2**2]])
        c = m2 * l1 * l2 * sp.sin(q2 - q1)
        C = sp.Matrix([[0, -c * v2], [-c * v1, 0]])
        G = sp.Matrix([-(m1 + m2) * l1**2, -m2 * l2 * g * sp.sin(q2)])
    else:
        c2 = sp.cos(q2)
        M = sp.Matrix([[m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2), m2 * (l2**2 + l1 * l2 * c2)],
                       [m2 * (l2**2 + l1 * l2 * c2), m2 * l2**2]])
        h = -m2 * l1 * l2 * sp.sin(q2)
        C = sp.Matrix([[h * v2, h * (v1 + v2)], [-h * v1, 0]])
        G = sp.Matrix([(m1 + m2) * g * l1 * sp.cos(q1) + m2 * g * l2 * sp.cos(q1 + q2), m2 * g * l2 * sp.cos(q1 + q2)])
    Q = [sp.Matrix([x.diff(t, k) for x in qf]) for k in range(5)]
    D = [sp.Matrix([x.diff(t, k) for x in df]) for k in range(3)]
    K, J, B = (sp.diag(*[sp.Float(x) for x in a]) for a in (Kv, Jv, Bv))
    Ki = K.inv()
    dM, ddM, dC, ddC, dG, ddG = M.diff(t), M.diff(t, 2), C.diff(t), C.diff(t, 2), G.diff(t), G.diff(t, 2)
    d2m = sp.Matrix([sp.Float(x) for x in d2])
    tau = (J * Ki * (M * Q[4] + 2 * dM * Q[3] + ddM * Q[2] + C * Q[3] + 2 * dC * Q[2] + ddC * Q[1] + K * Q[2] + ddG - D[2])
           + B * Ki * (M * Q[3] + dM * Q[2] + C * Q[2] + dC * Q[1] + K * Q[1] + dG - D[1])
           + M * Q[2] + C * Q[1] + G - D[0] - d2m)
    A = {4: J * Ki * M, 3: Ki * (2 * J * dM + B * M + J * C), 2: Ki * (J * ddM + 2 * J * dC + B * dM + B * C) + M + J,
         1: Ki * (J * ddC + B * dC) + C + B, 0: J * Ki * (ddG - D[2]) + B * Ki * (dG - D[1]) + G - D[0] - d2m}
    rep = {}
    for i in range(2):  # highest derivatives first
        for k in range(4, -1, -1):
            rep[qf[i].diff(t, k) if k else qf[i]] = jets[k][i]
        for k in range(2, -1, -1):
            rep[df[i].diff(t, k) if k else df[i]] = d1j[k][i]

    def num(e):
        return np.array(e.subs(rep).evalf(), dtype=float)

    return num(tau).ravel(), {k: num(v) for k, v in A.items()}


@pytest.mark.parametrize("kind", ["paper-printed", "two-link-physical"])
def test_appendix_constant_parameters(kind, rng):
    Kv, Jv, Bv = np.array([100.0, 80.0]), np.array([1.0, 1.3]), np.array([0.9, 0.6])
    flat = symbolic.derive(kind, stiffness=Kv, motor_inertia=Jv, motor_damping=Bv)
    jets, d1j, d2 = rng.normal(size=(5, 2)), rng.normal(size=(3, 2)), rng.normal(size=2)
    tau_ref, A_ref = _appendix_reference(kind, PARAMS, Kv, Jv, Bv, jets, d1j, d2)
    out = flat.evaluate(jets, d1j, d2)
    assert np.allclose(out.tau, tau_ref, rtol=1e-12, atol=1e-11)
    assert np.allclose(out.gamma, tau_ref - A_ref[4] @ jets[4], rtol=1e-12, atol=1e-11)
    # our collected coefficients, evaluated through the program
    Aw = flat.appendix(expand=False)
    keys = (4, 3, 2, 1, 0)
    f = flat.compile([e for k in keys for e in Aw[k]])
    args = ([jets[k] for k in range(5)] + [d1j[k] for k in range(3)] + [d2]
            + [Kv, np.zeros(2), np.zeros(2), Jv, Bv, np.ones(2), np.zeros(2), np.zeros(2), Kv, Jv, np.ones(2), []])
    vals = np.array(f(*args), dtype=float)
    pos = 0
    for k in keys:
        size = A_ref[k].size
        assert np.allclose(vals[pos:pos + size].reshape(A_ref[k].shape), A_ref[k], rtol=1e-12, atol=1e-11), k
        pos += size
    # A4 = J K⁻¹ M, symbolically, with M re-typed here (not the package's, from which A4 is built)
    S, L = flat.symbols, flat.links
    m1, m2, l1, l2 = (sp.Float(PARAMS[k]) for k in ("m1", "m2", "l1", "l2"))
    s1, s2 = L.s
    m1, m2 = s1 * m1, s2 * m2
    q1, q2 = L.q
    if kind == "paper-printed":
        m12 = m1 * l1 * l2 * sp.cos(q1 - q2)
        M = sp.Matrix([[(m1 + m2) * l1**2, m12], [m12, m2 * l2**2]])
    else:
        m12 = m2 * (l2**2 + l1 * l2 * sp.cos(q2))
        M = sp.Matrix([[m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * sp.cos(q2)), m12], [m12, m2 * l2**2]])
    ref = sp.diag(*S.J) * sp.diag(*[1 / k for k in S.K]) * M
    assert sp.simplify(flat.appendix()[4] - ref) == sp.zeros(2, 2)


@pytest.mark.slow  # 5 s
def test_appendix_sums_to_tau_spatial(spatial_flat_tv, rng):
    """Σ A_k q⁽ᵏ⁾ + A0 = τ, with the rate terms, on the 3-joint spatial arm."""
    flat = spatial_flat_tv
    Aw = flat.appendix(expand=False)
    S = flat.symbols
    qs = [sp.Matrix(S.q4), sp.Matrix(S.q3), sp.Matrix(S.qdd), sp.Matrix(S.qd)]
    total = Aw[4] * qs[0] + Aw[3] * qs[1] + Aw[2] * qs[2] + Aw[1] * qs[3] + Aw[0]
    f = flat.compile(list(total) + list(flat.tauw))
    args = [rng.normal(size=3) for _ in range(9)]
    args += [K3, rng.normal(size=3) * 5, rng.normal(size=3), J3, B3, 1 + 0.1 * rng.normal(size=3),
             0.1 * rng.normal(size=3), 0.1 * rng.normal(size=3), K3, J3, np.ones(3), []]
    v = np.array(f(*args), dtype=float)
    assert np.allclose(v[:3], v[3:], rtol=1e-11, atol=1e-10)


# ------------------------------------------------------------------------------------------------
# α and ξ


def test_xi_is_minus_alpha0_gamma_when_true_is_nominal(spatial_flat, tmp_path, rng):
    """ξ and α of the symbolic map against the numeric ones (α from the kernels' CRBA and a
    solve, ξ from the exact reverse map of the true state, an ABA route), nominal and true ≠
    nominal (ξ = (α − α0)τ − αΓ, eq. 4). Bounds: a solve with M, 64 ε κ(M) on the entries'
    size (ξ: × the cancellation |α0||τ| / |ξ|)."""
    from flexjoint import flatness

    robot = flexjoint.load(spatial_3dof_urdf(tmp_path), stiffness=K3, motor_inertia=J3,
                           motor_damping=B3)
    jets = rng.normal(size=(5, 3))
    d1, d2 = rng.normal(size=(3, 3)), rng.normal(size=3)
    kappa = np.linalg.cond(robot.mass_matrix(jets[0]))
    alpha = flatness.alpha(robot, jets[0])
    out = spatial_flat.evaluate(jets, np.zeros((3, 3)), np.zeros(3))
    assert np.abs(out.alpha - alpha).max() <= 64 * EPS * kappa * np.abs(alpha).max()
    assert np.abs(out.alpha0 - alpha).max() <= 64 * EPS * kappa * np.abs(alpha).max()
    fw = flatness.forward(robot, jets)
    x = np.concatenate([jets[0], jets[1], fw.theta, fw.dtheta])
    xi = flatness.reverse(robot, x, fw.tau).xi
    cancel = (np.abs(alpha) @ np.abs(fw.tau)).max()
    assert np.abs(out.xi - xi).max() <= 64 * EPS * kappa * cancel
    assert np.abs(xi + alpha @ fw.gamma).max() <= 64 * EPS * kappa * cancel  # ξ = −α0Γ
    # true ≠ nominal
    true = dict(stiffness=K3 * 1.1, motor_inertia=J3 * 0.9, mass_scale=[1.2, 0.8, 1.1])
    other = spatial_flat.evaluate(jets, d1, d2, **true)
    P = flatness.FlatParameters(K=np.stack([K3 * 1.1, np.zeros(3), np.zeros(3)]),
                                J=np.stack([J3 * 0.9, np.zeros(3), np.zeros(3)]), B=B3,
                                s=np.stack([np.array(true["mass_scale"]), np.zeros(3), np.zeros(3)]))
    fw = flatness.forward(robot, jets, d1, d2, params=P)
    x = np.concatenate([jets[0], jets[1], fw.theta, fw.dtheta])
    xi = flatness.reverse(robot, x, fw.tau, d1, d2, params=P).xi
    cancel = (np.abs(alpha) @ np.abs(fw.tau)).max()
    assert np.abs(other.xi - xi).max() <= 64 * EPS * kappa * cancel


def test_symbolic_xi_two_link(rng):
    flat = symbolic.derive("paper-printed")
    S = flat.symbols
    same = {**dict(zip(S.K, S.K0)), **dict(zip(S.J, S.J0)), **dict(zip(S.s, S.s0))}
    zero_d = {x: 0 for x in S.d1 + S.d1d + S.d1dd + S.d2}
    expr = (flat.xi + flat.alpha0 * flat.gamma).xreplace(same).xreplace(zero_d)
    vals = {x: v for x, v in zip(S.q + S.qd + S.qdd + S.q3 + S.q4, rng.normal(size=10))}
    vals.update({x: v for x, v in zip(S.K0 + S.J0 + S.s0 + S.B, [100, 90, 1, 1.2, 1, 1, 0.9, 0.9])})
    assert np.abs(np.array(expr.xreplace(vals).evalf(), float)).max() < 1e-9
    A = flat.alpha.xreplace({**vals, **dict(zip(S.K, [100, 90])), **dict(zip(S.J, [1, 1.2])),
                             **dict(zip(S.s, [1, 1]))})
    M = np.array(flat.links.M.xreplace({**vals, **dict(zip(S.s, [1, 1]))}).evalf(), float)
    assert np.allclose(np.array(A.evalf(), float), np.linalg.inv(M) @ np.diag([100 / 1, 90 / 1.2]))


# ------------------------------------------------------------------------------------------------
# time-varying parameters: the rate terms


@pytest.mark.slow  # 4.5 s: the time-varying SymPy map
def test_time_varying_rates_by_finite_differences(spatial, spatial_flat_tv, rng):
    """Paper's variations: K + 5cos(0.5t), J + 0.2 sin(0.2t), mass + 0.2 sin(0.5t) (per body)."""
    n = 3
    masses = np.array([spatial.inertias[j].mass for j in range(1, 4)])
    traj = Sinusoids(rng, n, amplitude=[0.8, 0.8, 0.06])
    dist = Sinusoids(rng, n, amplitude=[1.5, 1.0, 2.0], omegas=(0.9,))
    d2 = rng.normal(size=n)

    def K(t):
        return np.array([K3 + 5 * np.cos(0.5 * t), -2.5 * np.sin(0.5 * t) * np.ones(n), -1.25 * np.cos(0.5 * t) * np.ones(n)])

    def Jt(t):
        return J3 + 0.2 * np.sin(0.2 * t)

    def s(t):
        return np.array([1 + 0.2 * np.sin(0.5 * t) / masses, 0.1 * np.cos(0.5 * t) / masses,
                         -0.05 * np.sin(0.5 * t) / masses])

    def ev(t):
        return spatial_flat_tv.evaluate(traj.jets(t, 4), dist.jets(t, 2), d2, stiffness=K(t),
                                        motor_inertia=Jt(t), mass_scale=s(t))

    def theta_sym(t):
        return ev(t).theta

    def dtheta_sym(t):
        return ev(t).dtheta

    def theta_pin(t):  # independent: Pinocchio with the scaled inertias at time t
        qj = traj.jets(t, 2)
        model = spatial.copy()
        for j, f in enumerate(s(t)[0], start=1):
            I = model.inertias[j]
            model.inertias[j] = pin.Inertia(I.mass * f, I.lever, I.inertia * f)
        ID = pin.rnea(model, model.createData(), qj[0], qj[1], qj[2])
        return qj[0] + (ID - dist.jets(t, 0)[0]) / K(t)[0]

    h = 2e-3
    for t in (0.8, 3.1):
        out = ev(t)
        assert np.allclose(out.theta, theta_pin(t), rtol=0, atol=1e-13)
        tol1 = fd_tolerance(theta_sym, t, h, 1)
        assert np.all(np.abs(out.dtheta - d1_fd(theta_sym, t, h)) <= tol1)
        assert np.all(np.abs(out.dtheta - d1_fd(theta_pin, t, h)) <= tol1)
        assert np.all(np.abs(out.ddtheta - d1_fd(dtheta_sym, t, h)) <= fd_tolerance(dtheta_sym, t, h, 1))
        assert np.all(np.abs(out.ddtheta - d2_fd(theta_pin, t, h)) <= fd_tolerance(theta_pin, t, h, 2))
        tau = Jt(t) * out.ddtheta + B3 * out.dtheta + K(t)[0] * (out.theta - traj.jets(t, 0)[0]) - d2
        assert np.allclose(out.tau, tau, rtol=1e-12, atol=1e-10)
        # the rate terms matter: a constant-parameter map at the same values misses them
        frozen = spatial_flat_tv.evaluate(traj.jets(t, 4), dist.jets(t, 2), d2, stiffness=K(t)[0],
                                          motor_inertia=Jt(t), mass_scale=s(t)[0])
        assert np.abs(frozen.dtheta - out.dtheta).max() > 100 * tol1.max()


def test_constant_map_refuses_rates(spatial_flat):
    with pytest.raises(ValueError, match="time_varying"):
        spatial_flat.evaluate(np.zeros((5, 3)), stiffness=np.vstack([K3, np.ones(3)]))


# ------------------------------------------------------------------------------------------------
# through flexjoint.load and against the numeric flatness map


@pytest.mark.parametrize("name", ["two-link", "paper-printed", "two-link-closed-form"])
def test_robot_sources_match_numeric_flatness(name, rng):
    from flexjoint import flatness

    robot = flexjoint.load(name)
    flat = symbolic.derive(robot, time_varying=True)
    assert flat.links.kind == robot.links.kind
    jets, d1, d2 = rng.normal(size=(3, 5, 2)), rng.normal(size=(3, 3, 2)), rng.normal(size=(3, 2))
    P = flatness.FlatParameters(K=np.vstack([robot.K, rng.normal(size=(2, 2))]), J=np.vstack([robot.J, np.zeros((2, 2))]),
                                B=np.asarray(robot.B), s=np.vstack([1 + 0.1 * rng.normal(size=2), rng.normal(size=(2, 2))]))
    a = flat.evaluate(jets, d1, d2, params=P)
    b = flatness.forward(robot, jets, d1, d2, params=P)
    for k in ("theta", "dtheta", "ddtheta", "tau", "gamma"):
        ref = getattr(b, k)
        assert np.allclose(getattr(a, k), ref, rtol=1e-12, atol=1e-12 * max(1, np.abs(ref).max())), k
    q, v = jets[0, 0], jets[0, 1]
    M, C, G = flat.links.numeric()(q, v)
    assert np.allclose(M, robot.mass_matrix(q), atol=1e-12)
    assert np.allclose(C, robot.coriolis_matrix(q, v), atol=1e-12)
    assert np.allclose(G, robot.gravity(q), atol=1e-12)


def test_two_link_urdf_equals_closed_form(rng):
    a = symbolic.derive(flexjoint.load("two-link"))
    b = symbolic.derive(flexjoint.load("two-link-closed-form"))
    jets = rng.normal(size=(5, 5, 2))
    for k in ("theta", "dtheta", "ddtheta", "tau", "gamma"):
        assert np.allclose(getattr(a.evaluate(jets), k), getattr(b.evaluate(jets), k), rtol=1e-12, atol=1e-11)


@pytest.mark.slow  # the SymPy derivation of ur5: ≈ 20 s
def test_ur5_matches_numeric_flatness(ur5, rng):
    from flexjoint import flatness

    flat = symbolic.derive(ur5, time_varying=True, budget_s=120)
    assert flat.timings["links"] + flat.timings["flatness"] < 60
    n, nb = ur5.n, ur5.links.n_bodies
    jets = rng.normal(size=(2, 5, n))
    P = flatness.FlatParameters(K=np.vstack([ur5.K, 10 * rng.normal(size=(2, n))]), J=np.vstack([ur5.J, np.zeros((2, n))]),
                                B=np.asarray(ur5.B), s=np.vstack([np.ones(nb), 0.1 * rng.normal(size=(2, nb))]))
    a, b = flat.evaluate(jets, params=P), flatness.forward(ur5, jets, params=P)
    for k in ("theta", "dtheta", "ddtheta", "tau", "gamma"):
        ref = getattr(b, k)
        assert np.allclose(getattr(a, k), ref, rtol=1e-11, atol=1e-11 * max(1, np.abs(ref).max())), k


# ------------------------------------------------------------------------------------------------
# cost, presentation, bad input


def test_operation_count_and_timings(spatial_flat):
    ops = spatial_flat.operation_count()
    assert 1000 < ops < 200_000
    assert {"links", "flatness"} <= set(spatial_flat.timings)
    spatial_flat.numeric()
    assert "lambdify" in spatial_flat.timings


def test_budget(spatial):
    with pytest.raises(symbolic.DerivationTimeout, match="budget_s"):
        symbolic.derive(spatial, budget_s=1e-4)
    with pytest.raises(ValueError, match="budget_s"):
        symbolic.derive(spatial, budget_s=0)


def test_latex_two_link():
    tex = symbolic.appendix_latex("paper-printed")
    for piece in (r"A_{4}", r"q^{(4)}", r"\dddot{q}", r"\ddot{q}", r"\dot{q}", "J_{1}", "K_{1}", "m_{1}"):
        assert piece in tex
    tex_tv = symbolic.appendix_latex("two-link-physical", time_varying=True)  # expand + factor_terms
    assert r"\dot{K}_{1}" in tex_tv and r"\dot{s}_{2}" in tex_tv


def test_time_functions_form():
    flat = symbolic.derive("paper-printed")
    th = flat.to_time_functions(flat.theta)
    assert th.free_symbols >= {sp.Symbol("t", real=True)}
    assert any(isinstance(d, sp.Derivative) for d in th.atoms(sp.Derivative))
    # d/dt along the chain equals SymPy's d/dt on the q(t) form
    t = sp.Symbol("t", real=True)
    lhs = flat.to_time_functions(flat.dt(flat.theta[1]))
    assert sp.simplify(lhs - th[1].diff(t)) == 0


def test_bad_input(spatial, spatial_flat):
    with pytest.raises(ValueError, match="jets"):
        spatial_flat.evaluate(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="d1_jets"):
        spatial_flat.evaluate(np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="simplify"):
        symbolic.derive(spatial, simplify=True)
    with pytest.raises(ValueError, match="stiffness"):
        symbolic.derive("paper-printed").evaluate(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="source"):
        symbolic.derive(42)
    ball = pin.Model()
    j = ball.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    ball.appendBodyToJoint(j, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    with pytest.raises(ValueError, match="lock"):
        symbolic.link_dynamics(ball)
    # a continuous joint (nq = 2) is a revolute joint without limits: taken as the RZ joint it is
    cont, rev = pin.Model(), pin.Model()
    for model, jm in ((cont, pin.JointModelRUBZ()), (rev, pin.JointModelRZ())):
        j = model.addJoint(0, jm, pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0])), "wheel")
        model.appendBodyToJoint(j, pin.Inertia(1.0, np.array([0.2, 0.0, 0.0]), np.diag([0.01, 0.02, 0.03])),
                                pin.SE3.Identity())
    q, qd = np.array([2.5]), np.array([0.7])
    for x, y in zip(symbolic.link_dynamics(cont).numeric()(q, qd), symbolic.link_dynamics(rev).numeric()(q, qd)):
        np.testing.assert_array_equal(x, y)


def test_simplify_two_link_keeps_values(rng):
    a = symbolic.derive("two-link-physical", simplify=True)
    b = symbolic.derive("two-link-physical")
    jets = rng.normal(size=(5, 2))
    kw = dict(stiffness=[100.0, 100.0], motor_inertia=[1.0, 1.0], motor_damping=[0.9, 0.9])
    assert np.allclose(a.evaluate(jets, **kw).tau, b.evaluate(jets, **kw).tau, rtol=1e-12)


def test_spatial_arm_symbolic_equals_numeric_flatness(tmp_path, spatial_flat_tv, rng):
    """The 3-joint spatial arm (non-parallel axes, one prismatic joint) loaded as a flexjoint
    robot: the SymPy map (rate terms included) equals the numeric jet-RNEA map to rounding
    (bounds below) for θ, θ̇, τ and ξ, with time-varying K, J, mass scales and disturbances."""
    import flexjoint
    from flexjoint import flatness

    robot = flexjoint.load(spatial_3dof_urdf(tmp_path), stiffness=K3, motor_inertia=J3,
                           motor_damping=B3)
    n, nb = robot.n, robot.links.n_bodies
    N = 40
    jets = rng.normal(size=(N, 5, n))
    d1 = rng.normal(size=(N, 3, n))
    d2 = rng.normal(size=(N, n))
    P = flatness.FlatParameters(
        K=np.stack([K3 * (1 + 0.05 * rng.normal(size=(N, n))), rng.normal(size=(N, n)),
                    rng.normal(size=(N, n))], axis=1),
        J=np.stack([J3 * (1 + 0.05 * rng.normal(size=(N, n))), np.zeros((N, n)),
                    np.zeros((N, n))], axis=1),
        B=B3,
        s=np.stack([1 + 0.05 * rng.normal(size=(N, nb)), 0.1 * rng.normal(size=(N, nb)),
                    0.1 * rng.normal(size=(N, nb))], axis=1),
    )
    a = spatial_flat_tv.evaluate(jets, d1, d2, params=P)
    b = flatness.forward(robot, jets, d1, d2, params=P)
    # Bounds from the computation: θ, θ̇, θ̈, τ, Γ are RNEA-type sums (no solve), 64 ε × the
    # largest entry (measured ≤ 1.6e-15 relative); ξ needs α0 (a solve with M): 64 ε κ(M) × the
    # cancellation max|α0||τ| / max|ξ| (measured 2.5e-13 with κ ≤ 480, bound ≈ 7e-12).
    for key in ("theta", "dtheta", "ddtheta", "tau", "gamma"):
        x, y = getattr(a, key), getattr(b, key)
        assert np.abs(x - y).max() <= 64 * EPS * np.abs(y).max(), key
    x = np.concatenate([jets[:, 0], jets[:, 1], b.theta, b.dtheta], axis=1)
    xi = flatness.reverse(robot, x, b.tau, d1, d2, params=P).xi
    kappa = max(np.linalg.cond(robot.mass_matrix(q)) for q in jets[:, 0])
    cancel = max((np.abs(flatness.alpha(robot, q)) @ np.abs(u)).max() for q, u in zip(jets[:, 0], b.tau))
    assert np.abs(a.xi - xi).max() <= 64 * EPS * kappa * max(cancel, np.abs(xi).max())
