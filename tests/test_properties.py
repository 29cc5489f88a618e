"""Property-based tests (hypothesis) on random valid arms.

Each example is an arm drawn here and written as URDF text with the flexjoint spring–motor
extension, then loaded by :func:`flexjoint.load` as a user's file would be: a random *tree*
(each link's parent drawn among the links before it) of 1–4 revolute or prismatic joints with
unaligned axes, rotated joint placements, off-centre centres of mass, full rotational inertias
(principal moments obeying the triangle inequality, rotated), masses 0.3–4 kg and K, J, B drawn
per joint. On it:

- the compiled kernels (CRBA, RNEA, ABA with per-body mass scales) against Pinocchio;
- the flatness map's round trip (forward, then reverse of the state and torque it gives);
- the SymPy map against the numeric one (n ≤ 2 by default, n ≤ 3 under ``slow``);
- energy balance of the open-loop plant with B = 0, no input and no disturbance;
- an open loop driven by the flat torque τ(t) of a smooth q_r(t) from the flat state follows
  q_r(t).

Tolerances are computed per example: rounding ``c · n · ε`` on the size of the summed terms, ×
κ(M) where a solve is involved (c = 64, as in tests/test_kernels.py), and for integrations the
integrator's own error, estimated by a second run at a 100× tighter tolerance. hypothesis prints
the falsifying example and the seed (``--hypothesis-seed``) on failure. The default profile
keeps the file to ≈ 20 s after the first compile (most of it the SymPy derivations);
``pytest -m slow`` runs the larger profile (:data:`SLOW`, ≈ 2.5 min).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import flexjoint
from flexjoint import _kernels as K
from flexjoint import flatness, symbolic

EPS = np.finfo(float).eps
C = 64.0
_NS = 'xmlns:flexjoint="urn:flexjoint:urdf:1"'
#: Default and slow example counts: the default suite runs this file in a few seconds.
FAST = dict(deadline=None, max_examples=5, suppress_health_check=[HealthCheck.too_slow])
SLOW = dict(deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow])
GRAVITY = 9.81

# ----------------------------------------------------------------------------------------------
# random arms


@dataclass(frozen=True)
class Arm:
    """A drawn arm: the URDF text, the loaded robot and what was drawn."""
    urdf: str
    robot: flexjoint.FlexibleJointRobot
    parents: tuple[int, ...]
    kinds: tuple[str, ...]


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _rpy_matrix(rpy):
    return pin.rpy.rpyToMatrix(*rpy)


def _f(x: float) -> str:
    return repr(float(x))  # exact round trip through the URDF text


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


floats = st.floats


@st.composite
def arm_parts(draw, max_n: int = 4):
    """The drawn numbers of one arm (tree, joints, inertias, spring data)."""
    n = draw(st.integers(1, max_n))
    parents = tuple(draw(st.integers(0, i)) for i in range(n))  # link i+1's parent, 0 = base
    kinds = tuple(draw(st.sampled_from(["revolute", "prismatic"])) for _ in range(n))
    vec3 = st.tuples(*[floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.3)
    axes = [_unit(draw(vec3)) for _ in range(n)]
    xyz = [np.array(draw(st.tuples(*[floats(-0.3, 0.3)] * 3))) for _ in range(n)]
    rpy = [np.array(draw(st.tuples(*[floats(-np.pi, np.pi)] * 3))) for _ in range(n)]
    bodies = []
    for _ in range(n):
        a, b = draw(floats(0.005, 0.05)), draw(floats(0.005, 0.05))
        lo, hi = abs(a - b) + 1e-3, a + b - 1e-3
        c = lo + draw(floats(0, 1)) * (hi - lo)
        R = _rpy_matrix(draw(st.tuples(*[floats(-np.pi, np.pi)] * 3)))
        bodies.append((draw(floats(0.3, 4.0)), np.array(draw(st.tuples(*[floats(-0.1, 0.1)] * 3))),
                       R @ np.diag([a, b, c]) @ R.T))
    spring = [(draw(floats(50, 500)), draw(floats(0.1, 2.0)), draw(floats(0.0, 2.0))) for _ in range(n)]
    return n, parents, kinds, axes, xyz, rpy, bodies, spring


def arm_urdf(parts, damping: bool = True) -> str:
    """URDF text of drawn ``parts`` (``damping=False``: B = 0 on every joint)."""
    n, parents, kinds, axes, xyz, rpy, bodies, spring = parts
    lines = [f'<?xml version="1.0"?>\n<robot name="drawn" {_NS}>',
             ('<link name="link0"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.0"/>'
              '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>')]
    for i in range(n):
        m, com, I = bodies[i]
        lines.append(f'<link name="link{i + 1}"><inertial><origin xyz="{_vec(com)}" rpy="0 0 0"/>'
                     f'<mass value="{_f(m)}"/><inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" '
                     f'ixz="{_f(I[0, 2])}" iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>'
                     '</inertial></link>')
        lim = "3.0" if kinds[i] == "revolute" else "0.5"
        lines.append(f'<joint name="j{i + 1}" type="{kinds[i]}"><parent link="link{parents[i]}"/>'
                     f'<child link="link{i + 1}"/><origin xyz="{_vec(xyz[i])}" rpy="{_vec(rpy[i])}"/>'
                     f'<axis xyz="{_vec(axes[i])}"/><limit lower="-{lim}" upper="{lim}" effort="100" '
                     'velocity="10"/></joint>')
    for i, (k, j, b) in enumerate(spring):
        lines.append(f'<flexjoint:transmission joint="j{i + 1}" stiffness="{_f(k)}" '
                     f'motor_inertia="{_f(j)}" motor_damping="{_f(b if damping else 0.0)}"/>')
    lines.append(f'<flexjoint:gravity value="0 0 {_f(-GRAVITY)}"/>')
    lines.append("</robot>")
    return "\n".join(lines)


def load_arm(parts, damping: bool = True) -> Arm:
    text = arm_urdf(parts, damping)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "drawn.urdf"
        path.write_text(text)
        robot = flexjoint.load(str(path))
    return Arm(text, robot, parts[1], parts[2])


def arms(max_n: int = 4, damping: bool = True):
    return arm_parts(max_n).map(lambda p: load_arm(p, damping))


@st.composite
def states(draw, n: int, count: int = 3):
    """``count`` (q, v, a, tau, s) drawn for an n-joint arm (q within the joint limits)."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-0.5, 0.5, n), rng.normal(0, 1.0, n), rng.normal(0, 2.0, n),
             rng.normal(0, 5.0, n), rng.uniform(0.5, 1.5, n)) for _ in range(count)]


def _scaled(model, s):
    m = model.copy()
    for j in range(1, m.njoints):
        Y = m.inertias[j]
        m.inertias[j] = pin.Inertia(Y.mass * s[j - 1], Y.lever, Y.inertia * s[j - 1])
    return m


def _pin_M(model, data, q):
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def test_drawn_arms_are_what_was_drawn():
    """The generator's arms load with the drawn tree, joint kinds and unaligned axes (so the
    properties below run on what the docstring says)."""
    rng = np.random.default_rng(3)
    parts = (3, (0, 0, 1), ("revolute", "prismatic", "revolute"),
             [_unit(rng.normal(size=3)) for _ in range(3)], [rng.uniform(-0.3, 0.3, 3) for _ in range(3)],
             [rng.uniform(-3, 3, 3) for _ in range(3)],
             [(1.0 + i, np.zeros(3), np.diag([0.02, 0.03, 0.04])) for i in range(3)],
             [(100.0, 0.5, 0.7)] * 3)
    arm = load_arm(parts)
    model = arm.robot.links.model
    jid = {name: model.getJointId(name) for name in ("j1", "j2", "j3")}
    assert arm.robot.n == 3  # a tree: j1 and j2 on the base, j3 on j1's link
    assert [model.parents[jid[j]] for j in ("j1", "j2", "j3")] == [0, 0, jid["j1"]]
    assert "PrismaticUnaligned" in model.joints[jid["j2"]].shortname()
    assert "RevoluteUnaligned" in model.joints[jid["j1"]].shortname()
    np.testing.assert_array_equal(arm.robot.K, [100.0] * 3)
    np.testing.assert_array_equal(arm.robot.B, [0.7] * 3)
    assert [model.inertias[jid[j]].mass for j in ("j1", "j2", "j3")] == [1.0, 2.0, 3.0]


# ----------------------------------------------------------------------------------------------
# kernels vs Pinocchio


def _kernels_match_pinocchio(arm, data):
    robot = arm.robot
    model, n = robot.links.model, robot.n
    km = robot.kernel_model
    for q, v, a, tau, s in data.draw(states(n)):
        sm = _scaled(model, s)
        d = sm.createData()
        M = _pin_M(sm, d, q)
        # forward sums of ≤ n transformed inertias: c · n · ε · max|M|
        assert np.abs(K.crba(km, q, s) - M).max() <= C * n * EPS * np.abs(M).max()
        ref = pin.rnea(sm, d, q, v, a)
        scale = (np.abs(M) @ np.abs(a)).max() + np.abs(pin.rnea(sm, d, q, v, 0 * a)).max()
        assert np.abs(K.rnea(km, q, v, a, s, True) - ref).max() <= C * n * EPS * scale
        # a solve: c · n · ε · κ(M) · |q̈|
        ref = pin.aba(sm, d, q, v, tau)
        bound = C * n * EPS * np.linalg.cond(M) * max(np.abs(ref).max(), 1.0)
        assert np.abs(K.aba(km, q, v, tau, s, True) - ref).max() <= bound
        # the public methods (Pinocchio, scaled model of the package's own) agree too
        assert np.abs(robot.mass_matrix(q, mass_scale=s) - M).max() <= C * n * EPS * np.abs(M).max()


# ----------------------------------------------------------------------------------------------
# the flatness map


def both(body, **strategies):
    """``body`` as two tests: the default profile (:data:`FAST`) and, marked ``slow``, :data:`SLOW`."""
    fast = settings(**FAST)(given(**strategies)(body))
    slow = pytest.mark.slow(settings(**SLOW)(given(**strategies)(body)))
    return fast, slow


def _jets(rng, n):
    jets = rng.normal(size=(5, n))
    jets[0] = rng.uniform(-0.5, 0.5, n)
    return jets


def reverse_bound(robot, jets, x, tau, gamma):
    """Rounding bound of the reverse map's q̈…q⁗ and ξ over samples (N, ...).

    The reverse map reads q̈ from the spring, M q̈ = K(θ − q) − Cq̇ − G + d1, and q⁗ from its
    second derivative with θ̈ = J⁻¹(τ − Bθ̇ − K(θ − q) + d2): the rounding ε|θ| of θ − q is
    amplified by ω² = ‖M⁻¹‖ max K at each of the two steps, and the solves add κ(M). Bound:
    c · n · ε · κ(M) · max(ω⁴ max|x|, |α|(|τ| + |Γ|), |jets|). Measured: 2.9e-9 against a
    bound of 6.1e-7 on a 1-joint arm with ω² = 1e4; on six drawn 3-joint arms 1.4e-12…6.9e-10
    against 8e-9…5e-4 (loose by 10²–10⁶ where stiff springs meet light links, still far below
    the error of a wrong term, of the order of |q⁗| ≈ 1).
    """
    worst = 0.0
    for k in range(jets.shape[0]):
        M = robot.mass_matrix(jets[k, 0])
        omega2 = np.linalg.norm(np.linalg.inv(M), 2) * robot.K.max()
        alpha = flatness.alpha(robot, jets[k, 0])
        size = max(omega2**2 * np.abs(x[k]).max(),
                   (np.abs(alpha) @ (np.abs(tau[k]) + np.abs(gamma[k]))).max(), np.abs(jets[k]).max())
        worst = max(worst, np.linalg.cond(M) * size)
    return C * robot.n * EPS * worst


def _flatness_forward_then_reverse_round_trips(arm, seed):
    """forward(jets) → (θ, θ̇, τ); reverse(q, q̇, θ, θ̇, τ) gives the jets back, and the nominal
    ξ = q⁗ − α0τ equals −α0Γ (eq. 4 with true = nominal), to rounding amplified by κ(M)."""
    robot, n = arm.robot, arm.robot.n
    rng = np.random.default_rng(seed)
    jets, d1, d2 = _jets(rng, n), rng.normal(size=(3, n)), rng.normal(size=n)
    fw = flatness.forward(robot, jets, d1, d2)
    x = np.concatenate([jets[0], jets[1], fw.theta, fw.dtheta])
    rv = flatness.reverse(robot, x, fw.tau, d1, d2)
    alpha = flatness.alpha(robot, jets[0])
    bound = reverse_bound(robot, jets[None], x[None], fw.tau[None], fw.gamma[None])
    np.testing.assert_array_equal(rv.jets[:2], jets[:2])
    assert np.abs(rv.jets[2:] - jets[2:]).max() <= bound
    assert np.abs(rv.xi + alpha @ fw.gamma).max() <= bound


@settings(**dict(FAST, max_examples=1))  # SymPy derivations: 3–7 s each here (slow: n ≤ 3, more)
@given(parts=arm_parts(max_n=2), seed=st.integers(0, 2**32 - 1))
def test_symbolic_map_matches_numeric(parts, seed):
    _symbolic_vs_numeric(load_arm(parts), seed)


@pytest.mark.slow  # SymPy derivations of 3-joint arms: seconds each
@settings(**dict(SLOW, max_examples=15))
@given(parts=arm_parts(max_n=3), seed=st.integers(0, 2**32 - 1))
def test_symbolic_map_matches_numeric_slow(parts, seed):
    _symbolic_vs_numeric(load_arm(parts), seed)


def _symbolic_vs_numeric(arm, seed):
    """SymPy derivation (from the same Pinocchio model, an independent algebra) against the
    numeric jet-RNEA map: θ, θ̇, θ̈, τ, Γ are sums (c · n · ε · scale); ξ against the reverse
    map's (:func:`reverse_bound`)."""
    robot, n = arm.robot, arm.robot.n
    rng = np.random.default_rng(seed)
    jets = np.stack([_jets(rng, n) for _ in range(4)])
    d1, d2 = rng.normal(size=(4, 3, n)), rng.normal(size=(4, n))
    sym = symbolic.derive(robot).numeric()(jets, d1, d2)
    num = flatness.forward(robot, jets, d1, d2)
    for key in ("theta", "dtheta", "ddtheta", "tau", "gamma"):
        x, y = getattr(sym, key), getattr(num, key)
        assert np.abs(x - y).max() <= C * n * EPS * max(np.abs(y).max(), 1.0), key
    x = np.concatenate([jets[:, 0], jets[:, 1], num.theta, num.dtheta], axis=1)
    xi = flatness.reverse(robot, x, num.tau, d1, d2).xi
    assert np.abs(sym.xi - xi).max() <= reverse_bound(robot, jets, x, num.tau, num.gamma)


# ----------------------------------------------------------------------------------------------
# the open-loop plant


def _energy(robot, x):
    """Total energy [J] of eq. (1): link kinetic + gravity potential + motor kinetic + spring."""
    n = robot.n
    q, v, th, dth = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
    return (0.5 * v @ robot.mass_matrix(q) @ v + robot.links.potential_energy(q)
            + 0.5 * dth @ (robot.J * dth) + 0.5 * (th - q) @ (robot.K * (th - q)))


def _integrate(f, x0, T, rtol):
    sol = solve_ivp(f, (0.0, T), x0, method="DOP853", rtol=rtol, atol=rtol, dense_output=True)
    assert sol.success, sol.message
    return sol


def _undamped_unforced_plant_conserves_energy(arm, seed):
    """B = 0, τ = 0, no disturbance: E = ½q̇ᵀMq̇ + V + ½θ̇ᵀJθ̇ + ½(θ − q)ᵀK(θ − q) is constant.
    The integrator's error bounds the drift: a run at a 100× tighter tolerance estimates the
    error of the first, and E(t) − E(0) must be within |∇E| times that (a 1 % change of any
    term of E, or a missing term, is orders above it)."""
    robot, n = arm.robot, arm.robot.n
    assert np.all(robot.B == 0)
    rng = np.random.default_rng(seed)
    x0 = np.concatenate([rng.uniform(-0.3, 0.3, n), rng.normal(0, 0.5, n),
                         rng.uniform(-0.3, 0.3, n), rng.normal(0, 0.5, n)])
    tau = np.zeros(n)

    def f(t, x):
        return robot.state_derivative(t, x, tau)

    T = 0.5
    coarse, fine = _integrate(f, x0, T, 1e-9), _integrate(f, x0, T, 1e-11)
    ts = np.linspace(0, T, 26)
    xf, xc = fine.sol(ts).T, coarse.sol(ts).T
    E = np.array([_energy(robot, x) for x in xf])
    # |∇E| · the coarse run's error (≥ the fine run's): the energy drift the integrator allows
    step = 1e-6 * max(1.0, np.abs(xf).max())
    grad = max(np.abs([(_energy(robot, x + step * e) - _energy(robot, x - step * e)) / (2 * step)
                       for e in np.eye(4 * n)]).max() for x in xf[::5])
    allowed = 4 * n * grad * np.abs(xc - xf).max() + C * n * EPS * np.abs(E).max()
    assert np.abs(E - E[0]).max() <= allowed
    # the check has teeth: the energy is not trivially constant (it moves between its terms)
    kinetic = np.array([0.5 * x[n:2 * n] @ robot.mass_matrix(x[:n]) @ x[n:2 * n] for x in xf])
    assert np.ptp(kinetic) > 100 * allowed


def _flat_torque_open_loop_follows_the_flat_trajectory(arm, seed):
    """τ(t) = forward(q_r(t)).tau fed to eq. (1) from the flat state (q_r, q̇_r, θ, θ̇)(0)
    reproduces q_r(t): the deviation is the integrator's, within the error of a run at a 100×
    looser tolerance (which estimates it) plus rounding."""
    robot, n = arm.robot, arm.robot.n
    rng = np.random.default_rng(seed)
    amp, w = rng.uniform(0.05, 0.3, (n, 2)), rng.uniform(0.5, 2.0, (n, 2))
    ph, q0 = rng.uniform(0, 2 * np.pi, (n, 2)), rng.uniform(-0.3, 0.3, n)

    def jets(t):
        k = np.arange(5)[:, None, None]
        terms = amp * w ** k * np.sin(w * t + ph + k * np.pi / 2)
        out = terms.sum(axis=2)
        out[0] += q0
        return out

    def f(t, x):
        return robot.state_derivative(t, x, flatness.forward(robot, jets(t)).tau)

    j0 = jets(0.0)
    f0 = flatness.forward(robot, j0)
    x0 = np.concatenate([j0[0], j0[1], f0.theta, f0.dtheta])
    T = 1.0
    coarse, fine = _integrate(f, x0, T, 1e-8), _integrate(f, x0, T, 1e-10)
    ts = np.linspace(0, T, 21)
    ref = np.array([jets(t)[0] for t in ts])
    err = np.abs(fine.sol(ts)[:n].T - ref).max()
    assert err <= np.abs(coarse.sol(ts) - fine.sol(ts)).max() + C * n * EPS * np.abs(x0).max() * 1e3
    # the check has teeth: the arm moves far more than the error allowed
    assert np.ptp(ref, axis=0).max() > 1e3 * max(err, 1e-12)


# ----------------------------------------------------------------------------------------------
# the tests: each property in the default profile and, under ``slow``, the larger one

SEED = st.integers(0, 2**32 - 1)
test_kernels_match_pinocchio, test_kernels_match_pinocchio_slow = both(
    _kernels_match_pinocchio, data=st.data(), arm=arms())
test_flatness_round_trip, test_flatness_round_trip_slow = both(
    _flatness_forward_then_reverse_round_trips, arm=arms(), seed=SEED)
test_energy_balance, test_energy_balance_slow = both(
    _undamped_unforced_plant_conserves_energy, arm=arms(max_n=3, damping=False), seed=SEED)
test_flat_open_loop, test_flat_open_loop_slow = both(
    _flat_torque_open_loop_follows_the_flat_trajectory, arm=arms(max_n=3), seed=SEED)
