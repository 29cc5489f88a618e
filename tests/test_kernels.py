"""The compiled link-side kernels, one by one, against Pinocchio and the closed forms.

Each kernel (:func:`crba` / :func:`crba_into`, :func:`aba_into`, :func:`rnea` / :func:`rnea_into`,
:func:`id_jets`, the Cholesky pair and the α0 helpers, the flat buffers) is compared at seeded
random states with an independent computation: ``pin.crba`` (upper triangle, symmetrized here),
``pin.aba``, ``pin.rnea``, ``pin.computeRNEADerivatives``, ``inv(pin.crba)``, finite differences in
time, ``numpy.linalg.cholesky`` / ``solve``, and :class:`flexjoint.links.ClosedFormLinks`.

Robots: example-robot-data ur5, panda with its two finger joints locked, a generated spatial
chain (n = 16, :mod:`flexjoint.chains`), and a tree built here with every joint kind the
kernels resolve (revolute/prismatic, axis along ±x/±y/±z or unaligned, rotated placements,
off-centre centres of mass, full inertias), with per-body mass scales.

Tolerances: the kernels and Pinocchio evaluate the same sums in different orders, so forward
quantities (M, ID) agree to ``c · n · eps · scale`` with ``scale`` the magnitude of the summed
terms; solved quantities (q̈, M⁻¹y, Cholesky solves) add the conditioning, ``c · n · eps ·
cond(M) · scale``. ``c = 64`` covers the few dozen roundings per body of a spatial transform.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from numba import njit

import flexjoint
from flexjoint import _kernels as K
from flexjoint._kernels import calls as calls_mod
from flexjoint._kernels import jets, linalg, passes
from flexjoint import chains
from flexjoint.links import TABLE1_LINK_PARAMS, ClosedFormLinks

EPS = np.finfo(float).eps
C = 64.0
ARM_SPRING = dict(stiffness=1000.0, motor_inertia=0.5, motor_damping=1.0)


def _rpy(rng):
    return pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3))


def _inertia(rng):
    """A physically valid body inertia: principal moments obeying the triangle inequality."""
    a, b = rng.uniform(0.01, 0.05, 2)
    c = rng.uniform(abs(a - b) + 1e-3, a + b - 1e-3)
    R = _rpy(rng)
    return pin.Inertia(rng.uniform(0.5, 3.0), rng.uniform(-0.1, 0.1, 3),
                       R @ np.diag([a, b, c]) @ R.T)


def all_joint_kinds_model() -> pin.Model:
    """A 7-joint tree with every joint kind the kernels resolve differently.

    Parents (0 = base): 1 → base, 2 → 1, 3 → 2, 4 → 2 (a branch), 5 → 4, 6 → 1, 7 → 6.
    """
    rng = np.random.default_rng(11)
    joints = [
        (0, pin.JointModelRZ()),                                             # aligned revolute
        (1, pin.JointModelRevoluteUnaligned(np.array([0.0, 0.6, 0.8]))),     # unaligned revolute
        (2, pin.JointModelPrismaticUnaligned(np.array([0.6, 0.0, 0.8]))),    # unaligned prismatic
        (2, pin.JointModelPX()),                                             # aligned prismatic
        (4, pin.JointModelRevoluteUnaligned(np.array([0.0, -1.0, 0.0]))),    # −y: aligned, sign −1
        (1, pin.JointModelPrismaticUnaligned(np.array([0.0, 0.0, -1.0]))),   # −z prismatic
        (6, pin.JointModelRX()),
    ]
    model = pin.Model()
    for k, (parent, jm) in enumerate(joints):
        placement = pin.SE3(_rpy(rng), rng.uniform(-0.3, 0.3, 3))
        jid = model.addJoint(parent, jm, placement, f"j{k + 1}")
        model.appendBodyToJoint(jid, _inertia(rng), pin.SE3.Identity())
    return model


def base_branches_model() -> pin.Model:
    """A tree with three joints on the base (two arms of a torso, say): 1, 2 and 4 → base,
    3 → 2, 5 → 4. Every base joint after the first once got the previous body's force as its
    gravity in the compiled RNEA (found by tests/test_properties.py); serial chains have one."""
    rng = np.random.default_rng(12)
    joints = [(0, pin.JointModelRZ()), (0, pin.JointModelRY()),
              (2, pin.JointModelRevoluteUnaligned(np.array([0.6, 0.0, 0.8]))),
              (0, pin.JointModelPrismaticUnaligned(np.array([0.0, 0.6, 0.8]))), (4, pin.JointModelRX())]
    model = pin.Model()
    for k, (parent, jm) in enumerate(joints):
        placement = pin.SE3(_rpy(rng), rng.uniform(-0.3, 0.3, 3))
        jid = model.addJoint(parent, jm, placement, f"j{k + 1}")
        model.appendBodyToJoint(jid, _inertia(rng), pin.SE3.Identity())
    return model


@pytest.fixture(scope="module")
def models():
    """name → Pinocchio model."""
    return {
        "ur5": flexjoint.load("ur5", **ARM_SPRING).links.model,
        "panda": flexjoint.load("panda", lock=("panda_finger_joint1", "panda_finger_joint2"),
                                **ARM_SPRING).links.model,
        "chain16": chains.load_chain(16, "spatial").links.model,
        "all-kinds": all_joint_kinds_model(),
        "base-branches": base_branches_model(),
    }


NAMES = ["ur5", "panda", "chain16", "all-kinds", "base-branches"]


def _scaled(model, s):
    """A copy of ``model`` with body i's mass and rotational inertia scaled by ``s[i]``."""
    m = model.copy()
    for j in range(1, m.njoints):
        Y = m.inertias[j]
        m.inertias[j] = pin.Inertia(Y.mass * s[j - 1], Y.lever, Y.inertia * s[j - 1])
    return m


def _states(n, seed, count=4):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-1.5, 1.5, n), rng.normal(0, 1.0, n), rng.normal(0, 2.0, n),
               rng.normal(0, 5.0, n), rng.uniform(0.5, 1.5, n))


def _pin_M(model, data, q):
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T  # Pinocchio fills the upper triangle only


@pytest.mark.parametrize("name", NAMES)
def test_crba_and_crba_into_match_pinocchio(name, models):
    model = models[name]
    km = K.pack_pinocchio(model)
    n = model.nv
    ws = K.aba_workspace(n)
    M = np.full((n, n), np.nan)
    for q, v, a, tau, s in _states(n, 1):
        sm = _scaled(model, s)
        ref = _pin_M(sm, sm.createData(), q)
        K.crba_into(km, q, s, ws, M)
        # forward sums of ≤ n transformed inertias: c · n · eps · max|M|
        assert np.abs(M - ref).max() <= C * n * EPS * np.abs(ref).max()
        np.testing.assert_array_equal(M, M.T)
        np.testing.assert_array_equal(K.crba(km, q, s), M)


@pytest.mark.parametrize("name", NAMES)
def test_rnea_and_rnea_into_match_pinocchio(name, models):
    model = models[name]
    km = K.pack_pinocchio(model)
    n = model.nv
    ws = K.aba_workspace(n)
    out = np.empty(n)
    for q, v, a, tau, s in _states(n, 2):
        sm = _scaled(model, s)
        data = sm.createData()
        ref = pin.rnea(sm, data, q, v, a)
        # the size of the summed terms: |M||a| + |C v + G|
        scale = (np.abs(_pin_M(sm, data, q)) @ np.abs(a)).max() + \
            np.abs(pin.rnea(sm, data, q, v, 0 * a)).max()
        K.rnea_into(km, q, v, a, s, True, ws, out)
        assert np.abs(out - ref).max() <= C * n * EPS * scale
        np.testing.assert_array_equal(K.rnea(km, q, v, a, s, True), out)
        sm.gravity = pin.Motion.Zero()  # grav=False is the model without gravity
        K.rnea_into(km, q, v, a, s, False, ws, out)
        assert np.abs(out - pin.rnea(sm, sm.createData(), q, v, a)).max() <= C * n * EPS * scale


@pytest.mark.parametrize("name", NAMES)
def test_aba_and_the_inverse_mass_product_match_pinocchio(name, models):
    model = models[name]
    km = K.pack_pinocchio(model)
    n = model.nv
    ws = K.aba_workspace(n)
    out = np.empty(n)
    for q, v, a, tau, s in _states(n, 3):
        sm = _scaled(model, s)
        data = sm.createData()
        M = _pin_M(sm, data, q)
        cond = np.linalg.cond(M)
        ref = pin.aba(sm, data, q, v, tau)
        K.aba_into(km, q, v, tau, s, True, ws, out)
        # a solve: c · n · eps · cond(M) · |q̈|
        assert np.abs(out - ref).max() <= C * n * EPS * cond * np.abs(ref).max()
        np.testing.assert_array_equal(K.aba(km, q, v, tau, s, True), out)
        x = K.aba(km, q, np.zeros(n), tau, s, False)  # zero velocity, no gravity: M⁻¹ τ
        ref = np.linalg.inv(M) @ tau
        assert np.abs(x - ref).max() <= C * n * EPS * cond * np.abs(ref).max()


@pytest.mark.parametrize("name", NAMES)
def test_id_jets_orders_0_and_1_match_pinocchio(name, models):
    model = models[name]
    km = K.pack_pinocchio(model)
    n = model.nv
    data = model.createData()
    rng = np.random.default_rng(4)
    sj = np.zeros((2, n))
    sj[0] = 1.0
    for _ in range(3):
        qj = rng.normal(0, 0.8, (4, n))
        ID = K.id_jets(km, qj, sj, True)
        tau = pin.rnea(model, data, qj[0], qj[1], qj[2])
        dq, dv, da = pin.computeRNEADerivatives(model, data, qj[0], qj[1], qj[2])
        da = np.triu(da) + np.triu(da, 1).T
        d_id = dq @ qj[1] + dv @ qj[2] + da @ qj[3]  # the chain rule, exact
        scale0 = np.abs(da) @ np.abs(qj[2]) + np.abs(pin.rnea(model, data, qj[0], qj[1], 0 * qj[2]))
        scale1 = np.abs(dq) @ np.abs(qj[1]) + np.abs(dv) @ np.abs(qj[2]) + np.abs(da) @ np.abs(qj[3])
        assert np.abs(ID[0] - tau).max() <= C * n * EPS * scale0.max()
        assert np.abs(ID[1] - d_id).max() <= C * n * EPS * scale1.max()


@pytest.mark.parametrize("name", NAMES)
def test_id_jets_order_2_matches_finite_differences(name, models):
    """d²/dt² ID along q(t) = Σ_k q_k t^k / k! against a 5-point stencil of ``pin.rnea``."""
    model = models[name]
    km = K.pack_pinocchio(model)
    n = model.nv
    rng = np.random.default_rng(5)
    qj = rng.normal(0, 0.5, (5, n))
    s_jets = rng.normal(0, 0.1, (3, n))
    s_jets[0] += 1.0
    fact = np.array([1.0, 1.0, 2.0, 6.0, 24.0])

    def ID(t):
        p = lambda d: sum(qj[k] * t ** (k - d) / fact[k - d] for k in range(d, 5))  # noqa: E731
        s = s_jets[0] + s_jets[1] * t + s_jets[2] * t * t / 2
        sm = _scaled(model, s)
        return pin.rnea(sm, sm.createData(), p(0), p(1), p(2))

    def stencil(h):
        f = [ID(k * h) for k in (-2, -1, 0, 1, 2)]
        return (-f[0] + 16 * f[1] - 30 * f[2] + 16 * f[3] - f[4]) / (12 * h * h), f

    h = 2e-3
    d2, f = stencil(h)
    d2_2h, _ = stencil(2 * h)
    exact = K.id_jets(km, qj, s_jets, True)[2]
    # truncation ∝ h⁴: Richardson's (D(2h) − D(h)) / 15, × 4; rounding: each rnea carries
    # ≲ c · n · eps · |ID| amplified by the stencil's Σ|c| / 12 = 64 / 12 over h²
    tol = 4 * np.abs(d2_2h - d2).max() / 15 + \
        C * n * EPS * max(np.abs(x).max() for x in f) * (64 / 12) / h**2
    assert np.abs(exact - d2).max() <= tol
    assert tol < 1e-4 * (1.0 + np.abs(exact).max())  # the check has teeth


@pytest.mark.parametrize("name", NAMES)
def test_cholesky_pair_and_alpha0_helpers(name, models):
    model = models[name]
    km = K.pack_pinocchio(model)
    n = model.nv
    ws = K.aba_workspace(n)
    rng = np.random.default_rng(6)
    K0 = rng.uniform(100.0, 2000.0, n)  # nominal stiffness [N·m/rad]
    J0 = rng.uniform(0.2, 2.0, n)  # nominal motor inertia [kg·m²]
    kj = K0 / J0
    ones = np.ones(n)
    L = np.empty((n, n))
    out = np.empty(n)
    A = np.empty((n, n))
    for q, v, a, x, s in _states(n, 7, count=3):
        M = _pin_M(model, model.createData(), q)
        cond = np.linalg.cond(M)
        assert K.alpha0_factor_into(km, q, ones, ws, L)
        ref_L = np.linalg.cholesky(M)
        assert np.abs(L - ref_L).max() <= C * n * EPS * cond * np.abs(ref_L).max()
        np.testing.assert_array_equal(np.triu(L, 1), 0.0)
        Lc = M.copy()
        assert K.cholesky_into(Lc)
        tol = C * n * EPS * cond * np.abs(np.linalg.solve(M, x)).max()
        K.cho_solve_into(Lc, x, out)
        assert np.abs(out - np.linalg.solve(M, x)).max() <= tol
        ref = np.linalg.solve(M, kj * x)
        K.alpha0_mul_into(L, K0, J0, x, out)
        assert np.abs(out - ref).max() <= C * n * EPS * cond * np.abs(ref).max()
        y = x.copy()
        K.alpha0_mul_into(L, K0, J0, y, y)  # in place
        np.testing.assert_array_equal(y, out)
        K.alpha0_inv_mul_into(L, K0, J0, x, out)  # a product: no conditioning, |M||x| / kj
        assert np.abs(out - (M @ x) / kj).max() <= C * n * EPS * ((np.abs(M) @ np.abs(x)) / kj).max()
        y = x.copy()
        K.alpha0_inv_mul_into(L, K0, J0, y, y)
        np.testing.assert_array_equal(y, out)
        K.alpha0_matrix_into(L, K0, J0, A)
        ref = np.linalg.solve(M, np.diag(kj))
        assert np.abs(A - ref).max() <= C * n * EPS * cond * np.abs(ref).max()
        for j in range(n):  # column j is the product of the unit vector, to the bit
            K.alpha0_mul_into(L, K0, J0, np.eye(n)[j], out)
            np.testing.assert_array_equal(A[:, j], out)
    indefinite = np.eye(n)
    indefinite[-1, -1] = -1.0
    assert not K.cholesky_into(indefinite)


@pytest.mark.parametrize("kind", ["paper-printed", "two-link-physical"])
def test_closed_forms_match_closed_form_links(kind):
    from flexjoint.links import TABLE1_LINK_PARAMS

    links = ClosedFormLinks(kind, TABLE1_LINK_PARAMS)
    km = K.closed_form_model(kind, dict(links.params))
    ws = K.aba_workspace(2)
    out = np.empty(2)
    M = np.empty((2, 2))
    for q, v, a, tau, s in _states(2, 8):
        Mr = links.mass_matrix(q, s)
        K.crba_into(km, q, s, ws, M)
        assert np.abs(M - Mr).max() <= C * EPS * np.abs(Mr).max()
        ref = links.inverse_dynamics(q, v, a, s)
        K.rnea_into(km, q, v, a, s, True, ws, out)
        scale = (np.abs(Mr) @ np.abs(a)).max() + np.abs(links.inverse_dynamics(q, v, 0 * a, s)).max()
        assert np.abs(out - ref).max() <= C * EPS * scale
        sj = np.vstack([s, np.zeros(2)])
        qj = np.vstack([q, v, a, np.zeros(2)])
        assert np.abs(K.id_jets(km, qj, sj, True)[0] - ref).max() <= C * EPS * scale
        ref = links.forward_dynamics(q, v, tau, s)
        K.aba_into(km, q, v, tau, s, True, ws, out)
        cond = np.linalg.cond(Mr)
        assert np.abs(out - ref).max() <= C * EPS * cond * np.abs(ref).max()


@njit
def _per_call_loop(km, q, v, a, tau, s, ws, out, L, K0, J0, times, grav):
    # ``grav`` comes from Python (a plain bool): a literal True here would compile its own copy
    # of each kernel
    for _ in range(times):
        K.aba_into(km, q, v, tau, s, grav, ws, out)
        K.crba_into(km, q, s, ws, L)
        K.rnea_into(km, q, v, a, s, grav, ws, out)
        K.alpha0_factor_into(km, q, s, ws, L)
        K.alpha0_mul_into(L, K0, J0, tau, out)
        K.alpha0_inv_mul_into(L, K0, J0, tau, out)


def test_per_call_kernels_allocate_nothing(models):
    """``aba_into``, ``crba_into``, ``rnea_into`` and the α0 helpers allocate no NRT memory:
    a compiled loop of 1 or 21 rounds allocates the same (only the call's argument boxing)."""
    try:
        from numba.core.runtime import _nrt_python as nrt
        from numba.core.runtime import rtsys

        nrt.memsys_enable_stats()
    except (ImportError, AttributeError):  # pragma: no cover - numba internals moved
        pytest.skip("numba's NRT allocation statistics are not available")
    for name in ("ur5", "all-kinds"):
        km = K.pack_pinocchio(models[name])
        n = km.parent.shape[0]
        args = (km, *next(_states(n, 9))[:4], np.ones(n), K.aba_workspace(n), np.empty(n),
                np.empty((n, n)), np.full(n, 100.0), np.ones(n))
        _per_call_loop(*args, 1, True)  # compile
        counts = []
        for times in (1, 21):
            before = rtsys.get_allocation_stats().alloc
            _per_call_loop(*args, times, True)
            counts.append(rtsys.get_allocation_stats().alloc - before)
        assert counts[0] == counts[1], counts


def test_joint_kinds_are_resolved_once_when_packing(models):
    """``dof``: the motion component of an axis-aligned joint (signed by ``jsign``), −1 else."""
    km = K.pack_pinocchio(models["all-kinds"])
    # RZ → ω_z, unaligned revolute, unaligned prismatic, PX → v_x, revolute −y → ω_y (sign −1),
    # prismatic −z → v_z (sign −1), RX → ω_x
    np.testing.assert_array_equal(km.dof, [5, -1, -1, 0, 4, 2, 3])
    np.testing.assert_array_equal(km.jsign, [1, 1, 1, 1, -1, -1, 1])


def test_interruptible_turns_a_signal_raised_during_a_nogil_call_back_into_the_interrupt():
    """CPython reports a signal handler's exception raised as a GIL-releasing call returns as
    ``SystemError(... returned a result with an exception set)`` caused by it, possibly through
    a second such ``SystemError`` (numba's callback); ``interruptible`` re-raises the interrupt
    and leaves any other ``SystemError`` alone."""
    def interrupted(depth):
        def call():
            try:
                raise KeyboardInterrupt("SIGINT")
            except KeyboardInterrupt as ki:
                exc = ki
                for _ in range(depth):
                    try:
                        raise SystemError("returned a result with an exception set") from exc
                    except SystemError as wrapped:
                        exc = wrapped
                raise exc  # noqa: B904 (the chain built above is what is tested)
        return call

    for depth in (1, 2):
        with pytest.raises(KeyboardInterrupt, match="SIGINT"):
            K.interruptible(interrupted(depth))

    def plain_failure():
        raise SystemError("a real internal error")

    with pytest.raises(SystemError, match="real internal"):
        K.interruptible(plain_failure)
    assert K.interruptible(lambda a, b: a + b, 2, 3) == 5


@pytest.mark.parametrize("n", [K.CHOLESKY_REASSOC_MIN - 1, K.CHOLESKY_REASSOC_MIN, 64])
def test_cholesky_on_both_sides_of_the_reassociation_threshold(n):
    """Below ``CHOLESKY_REASSOC_MIN`` rows the factor is bit-identical to the sequential dot
    products (the same body compiled without reassociation); from it on, the reassociated factor
    still meets the Cholesky backward-error bound ``|L Lᵀ − M| ≤ c n eps |L| |L|ᵀ``
    (Higham, Thm 10.3) and equals numpy's factor to ``c n eps cond(M)``."""
    sequential = njit(error_model="numpy")(linalg.cholesky_sequential_into.py_func)
    rng = np.random.default_rng(n)
    X = rng.normal(size=(n, n))
    M = X @ X.T + 0.1 * n * np.eye(n)
    L = M.copy()
    assert K.cholesky_into(L)
    Ls = M.copy()
    assert sequential(Ls)
    if n < K.CHOLESKY_REASSOC_MIN:
        np.testing.assert_array_equal(L, Ls)
    np.testing.assert_array_equal(np.triu(L, 1), 0.0)
    bound = 2 * (n + 1) * EPS * (np.abs(L) @ np.abs(L).T)
    assert np.all(np.abs(L @ L.T - M) <= bound)
    ref = np.linalg.cholesky(M)
    assert np.abs(L - ref).max() <= C * n * EPS * np.linalg.cond(M) * np.abs(ref).max()


@pytest.mark.parametrize("name", NAMES + ["paper-printed", "two-link-physical"])
def test_flat_buffers_give_every_field_back(name, models):
    """``flatten`` / ``unflatten`` (compiled) round-trip every ``KernelModel`` field exactly, with
    its shape and dtype, and hand back the extra arrays after the model; the layout is the
    fields' own declarations, so a field of the wrong dimension is refused by name."""
    km = (K.closed_form_model(name, dict(TABLE1_LINK_PARAMS)) if name not in models
          else K.pack_pinocchio(models[name]))
    extra = (np.arange(6.0).reshape(2, 3), np.array([7.5]))
    fbuf, ibuf = K.flatten(km, *extra)
    back, tail = K.unflatten(fbuf, ibuf)
    assert tuple(back._fields) == K.KernelModel._fields
    for field in K.KernelModel._fields:
        a, b = np.asarray(getattr(km, field)), np.asarray(getattr(back, field))
        assert a.shape == b.shape and a.dtype.kind == b.dtype.kind, field
        np.testing.assert_array_equal(a, b, err_msg=field)
    np.testing.assert_array_equal(tail, np.concatenate([e.ravel() for e in extra]))
    with pytest.raises(ValueError, match="KernelModel.mass has 2 dimensions"):
        K.flatten(km._replace(mass=np.zeros((2, 1))))


def test_an_inlined_twin_is_the_same_function_inlined():
    """``inlined(f)`` is ``f``'s Python function with ``f``'s options and ``inline="always"``, so
    it computes what ``f`` computes (the loop's period calls such twins; the loop's own tests
    check its numbers against the kernels and Pinocchio). Not called from Python here: a twin
    called from Python compiles on its own, a chain ABA's worth of seconds."""
    twin = K.inlined(K.aba_into)
    assert twin.py_func is K.aba_into.py_func
    assert twin.targetoptions["inline"] == "always"
    assert {k: w for k, w in twin.targetoptions.items() if k != "inline"} == K.aba_into.targetoptions


@njit(cache=False)
def _chain_passes_inlined(km, q, v, tau, s, grav, ws, qdd, M, rnea_out):
    """The chain's ABA, CRBA and RNEA passes inlined into this function (as the loop body had
    them before they became the C functions of ``flexjoint._kernels.calls``)."""
    K.aba_chain_passes(km, q, v, tau, s, grav, ws, qdd)
    K.crba_chain_passes(km, q, s, ws, M)
    passes.rnea_chain_passes(km, q, v, tau, s, grav, ws, rnea_out)


@njit(cache=False)
def _jets_in_place(km, qj, sj, grav, out):
    """The jets of ID compiled into this function (not through a C function)."""
    if km.kind == K.CHAIN:
        jets.chain_id_jets(km, qj, sj, grav, out)
    else:
        jets.closed_id_jets(km, qj, sj, grav, out)


@pytest.mark.parametrize("name", NAMES)
def test_the_chain_c_functions_are_the_passes_bit_for_bit(name, models):
    """``aba_into``, ``crba_into``, ``rnea_into`` and ``id_jets`` reach a chain's passes through a
    table of addresses and shapes and a C function (``flexjoint._kernels.calls``): a wrong slot,
    shape or argument order would give other numbers (or none), not the same bits as the passes
    compiled in place."""
    km = K.pack_pinocchio(models[name])
    n, nb = km.parent.shape[0], km.mass.shape[0]
    ws = K.aba_workspace(n)
    rng = np.random.default_rng(29)
    for (q, v, tau, _, s), grav in zip(_states(n, 23), (True, False, True, False)):
        qdd, M, t = np.full(n, np.nan), np.full((n, n), np.nan), np.full(n, np.nan)
        K.aba_into(km, q, v, tau, s, grav, ws, qdd)
        K.crba_into(km, q, s, ws, M)
        K.rnea_into(km, q, v, tau, s, grav, ws, t)
        qdd_ref, M_ref, t_ref = np.full(n, np.nan), np.full((n, n), np.nan), np.full(n, np.nan)
        _chain_passes_inlined(km, q, v, tau, s, grav, K.aba_workspace(n), qdd_ref, M_ref, t_ref)
        assert qdd.tobytes() == qdd_ref.tobytes() and M.tobytes() == M_ref.tobytes()
        assert t.tobytes() == t_ref.tobytes()
        for order in (4, 5):  # the forward map's (3, n) jets of ID and the reverse map's (2, n)
            qj, sj = rng.normal(0, 0.8, (order, n)), rng.uniform(0.5, 1.5, (order - 2, nb))
            ref = np.full((order - 2, n), np.nan)
            _jets_in_place(km, qj, sj, grav, ref)
            assert K.id_jets(km, qj, sj, grav).tobytes() == ref.tobytes()


@pytest.mark.parametrize("kind", ["paper-printed", "two-link-physical"])
def test_the_closed_forms_jets_c_function_is_the_jets_bit_for_bit(kind):
    """A closed-form two-link's jets of ID through their C function, and compiled in place."""
    km = K.closed_form_model(kind, dict(TABLE1_LINK_PARAMS))
    rng = np.random.default_rng(31)
    for grav in (True, False):
        for order in (4, 5, 7):
            qj, sj = rng.normal(0, 0.8, (order, 2)), rng.uniform(0.5, 1.5, (order - 2, 2))
            ref = np.full((order - 2, 2), np.nan)
            _jets_in_place(km, qj, sj, grav, ref)
            assert K.id_jets(km, qj, sj, grav).tobytes() == ref.tobytes()
            # a view that is not C-contiguous is copied first, not read past its rows
            wide = np.zeros((order, 3))
            wide[:, ::2] = qj
            assert K.id_jets(km, wide[:, ::2], sj, grav).tobytes() == ref.tobytes()


def test_the_arrays_a_c_function_reads_are_alive_until_it_returns():
    """A temporary array given to a C function (a contiguous copy of a strided view, the scratch
    ``rnea`` allocates) lives until the call has returned: with glibc filling freed memory
    (``MALLOC_PERTURB_``), a call that read a freed copy would give other numbers (it did when
    the table was filled in one statement and the function called in the next)."""
    import os
    import subprocess
    import sys

    code = """if True:
        import numpy as np, flexjoint
        from flexjoint import _kernels as K
        for name in ("two-link", "paper-printed"):
            km = flexjoint.load(name).kernel_model
            rng = np.random.default_rng(3)
            qj, sj = rng.normal(0, 0.8, (5, 2)), rng.uniform(0.5, 1.5, (3, 2))
            wide = np.zeros((5, 3)); wide[:, ::2] = qj
            swide = np.zeros((3, 4)); swide[:, ::2] = sj
            assert K.id_jets(km, wide[:, ::2], swide[:, ::2], True).tobytes() == K.id_jets(km, qj, sj, True).tobytes()
            ws, tau = K.aba_workspace(2), np.empty(2)
            K.rnea_into(km, qj[0], qj[1], qj[2], sj[0], True, ws, tau)
            assert K.rnea(km, qj[0], qj[1], qj[2], sj[0], True).tobytes() == tau.tobytes()
        print("ok")
    """
    env = dict(os.environ, MALLOC_PERTURB_="165")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stdout + out.stderr


def test_each_use_names_the_c_functions_it_calls():
    """A chain's loop calls its ABA and CRBA, the flatness maps its jets (and the ABA or the
    RNEA); a closed form calls only its jets' function."""
    from flexjoint._kernels import calls

    assert calls.needed(K.CHAIN, "loop") == ("aba", "crba")
    assert calls.needed(K.CHAIN, "loop", "alpha0-recursive") == ("aba", "crba", "rnea")
    assert calls.needed((K.CHAIN, K.PRINTED), "reverse") == ("aba", "jets", "closed-jets")
    assert calls.needed(K.PRINTED, "loop") == ()
    assert calls.needed([K.PHYSICAL], "forward", "reverse") == ("closed-jets",)
    every = calls.needed(K.CHAIN, "loop", "alpha0-recursive", "forward", "reverse") + calls.needed(K.PRINTED, "reverse")
    assert sorted(every) == sorted(calls.FUNCTIONS)  # each function has a use


def test_a_call_table_holds_each_arrays_address_and_shape(models):
    from flexjoint._kernels import calls

    km = K.pack_pinocchio(models["all-kinds"])
    n = km.parent.shape[0]
    q, v, tau, s, out, ws = np.zeros(n), np.ones(n), np.ones(n), np.ones(n), np.zeros((n, n)), K.aba_workspace(n)
    tab = np.zeros(calls.SLOTS, np.int64)
    calls.table_into(tab, km, q, v, tau, s, out, ws)
    arrays = [getattr(km, f) for f in K.KernelModel._fields[1:]] + [q, v, tau, s, out, *ws]
    assert tab[0] == km.kind and len(arrays) == (calls.SLOTS - 1) // 4
    for k, a in enumerate(arrays):
        o = 1 + 4 * k
        shape = a.shape if a is not out else (n, n)
        assert tab[o] == a.ctypes.data and tuple(tab[o + 1:o + 1 + len(shape)]) == shape, k


@njit(cache=False)
def _jets_table(tab, km, qj, sj, out):
    calls_mod.fill_jets_table(tab, km, qj, sj, out)


def test_a_jets_table_holds_the_model_the_jets_and_the_output(models):
    km = K.pack_pinocchio(models["all-kinds"])
    n, nb = km.parent.shape[0], km.mass.shape[0]
    qj, sj, out = np.zeros((5, n)), np.ones((3, nb)), np.zeros((3, n))
    tab = np.zeros(calls_mod.SLOTS, np.int64)
    _jets_table(tab, km, qj, sj, out)
    slots = {k: getattr(km, f) for k, f in enumerate(K.KernelModel._fields[1:])} | {15: qj, 16: sj, 19: out}
    assert tab[0] == km.kind
    for k, a in slots.items():
        o = 1 + 4 * k
        assert tab[o] == a.ctypes.data and tuple(tab[o + 1:o + 1 + a.ndim]) == a.shape, k


def test_a_compiled_caller_resolves_the_c_functions_on_its_first_call():
    """No driver resolved them: the first ``aba_into`` of a fresh process resolves the ABA's (and
    only it) from compiled code, and gives this process's numbers."""
    import subprocess
    import sys

    code = ("import numpy as np, flexjoint; from flexjoint import _kernels as K; "
            "from flexjoint._kernels import calls; km = flexjoint.load('two-link').kernel_model; "
            "assert not calls.resolved('aba') and not calls.resolved('crba'); "
            "a = K.aba(km, np.array([0.3, -0.2]), np.array([0.1, 0.2]), np.array([1.0, 2.0]), np.ones(2)); "
            "assert calls.resolved('aba') and not calls.resolved('crba'); print(a.tobytes().hex())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    km = flexjoint.load("two-link").kernel_model
    here = K.aba(km, np.array([0.3, -0.2]), np.array([0.1, 0.2]), np.array([1.0, 2.0]), np.ones(2))
    assert out.stdout.strip() == here.tobytes().hex()
