"""The controller outside the simulator (flexjoint.control_loop) and simulate(plant=…): stepped
against flexjoint's own plant they reproduce simulate bit for bit (the same compiled steps in
the same order); against MuJoCo (an independent engine of the same equations) they agree to
what the two engines' rounding allows."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flexjoint import _kernels, chains, controllers, signals
from flexjoint import simulate as sim
from flexjoint.control_loop import ControlLoop, ControlLoopStopped, FlexjointPlant
from flexjoint.design import design
from flexjoint.errors import InvalidArgument, InvalidArgumentType
from flexjoint.experiments import Case, build, run_case
from flexjoint.plant import Plant

SPRING = {"stiffness": (1000.0,), "motor_inertia": (1.0,), "motor_damping": (1.0,)}
CASES = {
    "printed": dict(robot="paper-printed"),
    "physical": dict(robot="two-link"),
    "ur5": dict(robot="ur5", scenario="arm", **SPRING),
    "panda": dict(robot="panda", scenario="arm", **SPRING),
}
DURATION = 0.1
FIELDS = ("t", "q", "dq", "theta", "dtheta", "tau_cmd", "tau", "estimates", "S", "tau_v",
          "torque_variation", "torque_variation_end")


def _setup(name, scheme="csmc", compensation="none", duration=DURATION):
    return build(Case(**CASES[name], scheme=scheme, compensation=compensation, duration=duration))


def _simulate(s, **kw):
    c = s.case
    return sim.simulate(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt,
                        duration=c.duration, start=c.start, compute_xi=False, progress=False, **kw)


def _stepped(s, plant, loop=None):
    """The user's loop: reset both, then step the controller and the plant in turn; the torques."""
    loop = loop or ControlLoop(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt)
    y = plant.reset(sim.initial_state(s.robot, s.scenario, s.case.start))
    loop.reset(y)
    taus = np.empty((round(s.case.duration / s.dt), s.robot.n))
    for k in range(taus.shape[0]):
        taus[k] = loop.step(y)
        y = plant.step(taus[k])
    return taus, loop, plant


#: The default suite steps four of the sixteen combinations (each arm, each law, each
#: compensation at least once); the slow suite steps them all.
_QUICK = {("printed", "csmc", "none"), ("physical", "adrc", "model"), ("ur5", "csmc", "model"),
          ("panda", "adrc", "none")}
_MATRIX = [pytest.param(n, s, c, marks=() if (n, s, c) in _QUICK else pytest.mark.slow)
           for n in CASES for s in ("csmc", "adrc") for c in ("none", "model")]


@pytest.mark.parametrize("name, scheme, comp", _MATRIX)
def test_stepping_equals_simulate_bit_for_bit(name, scheme, comp):
    s = _setup(name, scheme, comp)
    ref = _simulate(s)
    assert ref.ok
    taus, loop, plant = _stepped(s, FlexjointPlant(s.robot, s.scenario, dt=s.dt))
    np.testing.assert_array_equal(taus, ref.tau)
    assert loop.k == taus.shape[0] and loop.t == pytest.approx(s.case.duration)
    np.testing.assert_array_equal(loop.estimates, _final_observer(s, ref))


def _final_observer(s, ref):
    """The GPIO state after the run's last period, from a run one period longer (its last log row)."""
    one_more = sim.simulate(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt,
                            duration=s.case.duration + s.dt, start=s.case.start,
                            compute_xi=False, progress=False)
    return one_more.estimates[-1]


@pytest.mark.parametrize("name", ["physical", pytest.param("ur5", marks=pytest.mark.slow)])
def test_simulate_with_flexjoints_plant_object_is_simulate(name):
    """simulate(plant=FlexjointPlant) drives the plant from Python, period by period; every log
    array equals the compiled loop's."""
    s = _setup(name, duration=0.2)
    a = _simulate(s)
    b = _simulate(s, plant=FlexjointPlant(s.robot, s.scenario, dt=s.dt))
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(b, f), getattr(a, f), err_msg=f)
    assert b.status == a.status == "ok" and b.meta["plant"] == "FlexjointPlant"


class QOnly:
    """A plant that reports only q (hardware): flexjoint's plant behind a narrower window."""

    def __init__(self, inner):
        self.inner, self.n, self.dt = inner, inner.n, inner.dt

    t = property(lambda self: self.inner.t)
    state = None

    def reset(self, x0, t0=0.0):
        return self.inner.reset(x0, t0)

    def step(self, tau):
        return self.inner.step(tau)


def test_a_plant_without_state_gives_the_same_torques_and_nan_velocities():
    s = _setup("physical", duration=0.2)
    a = _simulate(s)
    b = _simulate(s, plant=QOnly(FlexjointPlant(s.robot, s.scenario, dt=s.dt)))
    np.testing.assert_array_equal(b.tau, a.tau)
    np.testing.assert_array_equal(b.q, a.q)
    assert np.isnan(b.dq).all() and np.isnan(b.theta).all() and b.ok


def test_snapshot_and_restore_replay_the_same_torques():
    s = _setup("physical", duration=0.05)
    plant = FlexjointPlant(s.robot, s.scenario, dt=s.dt)
    loop = ControlLoop(s.robot, s.controller, s.scenario, dt=s.dt, chunk=64)
    y = plant.reset(sim.initial_state(s.robot, s.scenario, "rest"))
    loop.reset(y)
    for _ in range(100):
        y = plant.step(loop.step(y))
    snap, x, ys = loop.snapshot(), plant.state, y.copy()
    first = []
    for _ in range(150):  # across a chunk boundary of the reference
        first.append(loop.step(y).copy())
        y = plant.step(first[-1])
    loop.restore(snap)
    plant.reset(x, 100 * s.dt)
    y = ys
    for k in range(150):
        tau = loop.step(y)
        np.testing.assert_array_equal(tau, first[k])
        y = plant.step(tau)


def test_a_design_and_a_bare_reference():
    """A Design is a controller; a bare reference signal takes dt and the torque limit."""
    s = _setup("physical")
    d = design(s.robot)
    ref = signals.Sinusoids([[0.1], [0.2]], [[1.0], [2.0]])
    loop = ControlLoop(s.robot, d, ref, dt=1e-3, torque_limit=5.0)
    loop.reset(np.zeros(2))
    tau = loop.step(np.array([0.05, -0.05]))
    assert tau.shape == (2,) and np.all(np.abs(tau) <= 5.0) and not tau.flags.writeable
    assert loop.dt == 1e-3 and loop.k == 1


def test_bad_inputs_name_themselves():
    s = _setup("physical")
    loop = ControlLoop(s.robot, s.controller, s.scenario, dt=s.dt)
    for bad in ([0.0], [np.nan, 0.0], "ab"):
        with pytest.raises(InvalidArgument, match="^y"):
            loop.step(bad)
    with pytest.raises(InvalidArgument, match="^t0"):
        loop.reset(np.zeros(2), t0=0.5 * s.dt)
    with pytest.raises(InvalidArgument, match="^dt"):
        ControlLoop(s.robot, s.controller, signals.Constant([0.0, 0.0]))
    with pytest.raises(InvalidArgumentType, match="^scenario"):
        ControlLoop(s.robot, s.controller, "paper")
    with pytest.raises(InvalidArgument, match="^controller"):
        ControlLoop(s.robot, _PythonLaw(2), s.scenario)


class _PythonLaw(controllers.Controller):
    """A law written in Python (no compiled step): zero torque."""

    def __init__(self, n):
        self.observer_gains = controllers.ObserverGains.from_bandwidth(n, 40.0, 2)

    def compute(self, t, y, ref, z, alpha0, state):
        return np.zeros(self.n)


def test_a_tracking_bound_stops_the_loop():
    s = _setup("physical")
    loop = ControlLoop(s.robot, s.controller, s.scenario, dt=s.dt, tracking_bound=0.01)
    loop.reset(np.zeros(2))
    with pytest.raises(ControlLoopStopped, match="tracking lost"):
        loop.step(np.array([1.0, 0.0]))  # the reference starts near 0: 1 rad away
    assert not loop.ok
    with pytest.raises(ControlLoopStopped):
        loop.step(np.zeros(2))


def test_simulate_refuses_a_plant_that_does_not_fit():
    s = _setup("physical")
    with pytest.raises(InvalidArgumentType, match="^plant"):
        _simulate(s, plant=object())
    with pytest.raises(InvalidArgument, match="^plant"):
        _simulate(s, plant=FlexjointPlant(s.robot, s.scenario, dt=2 * s.dt))
    with pytest.raises(InvalidArgument, match="^substeps"):
        _simulate(s, plant=FlexjointPlant(s.robot, s.scenario, dt=s.dt), substeps=2)
    assert isinstance(FlexjointPlant(s.robot, s.scenario), Plant)


# ---------------------------------------------------------------------------------------------
# against MuJoCo: an independent engine of the same equations (rotor bodies, spring tendons)


def same_to_two_digits(a: np.ndarray, b: np.ndarray) -> bool:
    """Each |a_j − b_j| below half a unit of a_j's second significant digit (7.03e-6 and
    6.93e-6 are not the same to two digits; 7.03e-6 and 6.99e-6 are)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    unit = 10.0 ** (np.floor(np.log10(np.abs(a))) - 1)
    return bool(np.all(np.abs(a - b) < 0.5 * unit))


def _mujoco_pair(robot: str, scheme: str, duration: float):
    kw = dict(robot=robot, scenario="nominal", duration=duration, scheme=scheme)
    if robot != "two-link":
        kw.update(SPRING)
    a = Case(**kw)
    _, fj = run_case(a, keep=True, errors="raise")
    _, mj = run_case(a.replace(plant="mujoco"), keep=True, errors="raise")
    assert fj.ok and mj.ok and mj.meta["plant"] == "MuJoCoPlant"
    return fj, mj


def _last_second_max(res) -> np.ndarray:
    last = res.t >= res.t[-1] - 1.0 + 1e-12
    return np.abs(res.ref[:, 0] - res.q)[last].max(axis=0)


def test_same_to_two_digits_can_fail():
    assert same_to_two_digits([7.03e-6, 1.532e-3], [6.99e-6, 1.533e-3])
    assert not same_to_two_digits([7.03e-6], [6.93e-6])
    assert not same_to_two_digits([1.0e-3], [1.06e-3])


@pytest.mark.parametrize("robot", ["two-link", "ur5"])
def test_closed_loop_on_mujoco(robot):
    """1 s of the nominal scenario (MuJoCo applies no time-varying parameters between periods,
    so the nominal scenario is where the two plants are the same equations), through the same
    Case with plant="mujoco". ADRC is a smooth law: the two runs differ only by the engines'
    rounding, grown by the loop (measured 2e-13 rad on the two-link, 1.3e-10 on ur5; bound 1e-9).
    CSMC: the last second's max |e| per joint is the same to two significant digits (measured
    to better than 1e-4 relative): over the first second the error is the transient's, where
    |S| is far from 0 and both engines take the same sign(S) every period. At the chattering
    floor after it, last-bit differences flip some signs: see the slow test below."""
    pytest.importorskip("mujoco")
    fj, mj = _mujoco_pair(robot, "adrc", 1.0)
    assert np.abs(mj.q - fj.q).max() <= 1e-9
    fj, mj = _mujoco_pair(robot, "csmc", 1.0)
    ea, eb = _last_second_max(fj), _last_second_max(mj)
    assert same_to_two_digits(ea, eb), (ea, eb)


@pytest.mark.slow
@pytest.mark.parametrize("robot, two_digits", [("two-link", True), ("ur5", False), ("panda", False)])
def test_csmc_on_mujoco_at_the_chattering_floor(robot, two_digits):
    """3 s of CSMC, the last second at its chattering floor. The two-link's stays the same to two
    digits (measured 1e-4 relative). On ur5 and panda τ_v sits at 0 on some joints, where sign(S)
    is decided by the last bits of the state; the engines round differently, so some switches
    flip and a joint's floor differs between them: with the design's ω_c at 0.7 of the lowest
    mode, ur5's per-joint floors differ by up to 24 % (4.3e-6 vs 5.3e-6 rad; 7.1 % at the earlier
    0.5), while the arm's worst joint, the number tracking is judged by, agrees to 0.17 %
    (1.821e-5 vs 1.824e-5 rad); panda: 6 % per joint, 2.7 % on the worst. With the design's R6
    and R7 (ξ̂ half a period ahead, the GPIO's gravity start) the floors are 3–6× lower and the
    rounding decides more of them: ur5's worst joint 3.10e-6 vs 4.07e-6 rad (31 %), its joints
    within a factor 1.58; panda 2.85e-6 vs 3.44e-6 (21 %), 1.37 (measured 2026-12-24). The
    bounds: the worst joint within a factor 1.5, every joint within a factor 2, the positions
    within 1e-5 rad (measured 2e-6); each run still tracks."""
    pytest.importorskip("mujoco")
    fj, mj = _mujoco_pair(robot, "csmc", 3.0)
    ea, eb = _last_second_max(fj), _last_second_max(mj)
    if two_digits:
        assert same_to_two_digits(ea, eb), (ea, eb)
    else:
        assert max(ea.max(), eb.max()) <= 1.5 * min(ea.max(), eb.max()), (ea, eb)
        assert np.all(np.maximum(ea, eb) <= 2.0 * np.minimum(ea, eb)), (ea, eb)
        assert np.abs(mj.q - fj.q).max() <= 1e-5


def test_cli_simulate_plant_mujoco(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from flexjoint.cli import main

    out = tmp_path / "mj"
    assert main(["simulate", "--plant", "mujoco", "--robot", "ur5", "--stiffness", "1000", "--motor-inertia", "1",
                 "--motor-damping", "1", "--scenario", "nominal", "--duration", "0.05", "--out", str(out),
                 "--no-progress"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["settings"]["plant"] == "mujoco" and m["status"] == "ok"
    capsys.readouterr()
    assert main(["simulate", "--plant", "mujoco", "--robot", "paper-printed", "--duration", "0.05",
                 "--out", str(tmp_path / "pp")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--plant" in err[0] and not (tmp_path / "pp").exists()


# ---------------------------------------------------------------------------------------------
# the α_0 products by O(n) recursions (long chains)


@pytest.mark.parametrize("n, kind, every", [(12, "spatial", None), (16, "planar", 4)],
                         ids=["spatial-12", "planar-16-prismatic"])
def test_recursive_alpha0_equals_the_dense_products(n, kind, every, tmp_path, monkeypatch, rng):
    """From ``RECURSIVE_ALPHA0_MIN`` joints (here lowered to 2) the control period takes α_0⁻¹ v = (J_0/K_0)∘(M_0 v)
    by an RNEA and α_0 x = M_0⁻¹ (K_0/J_0 ∘ x) by an ABA, O(n), instead of on the Cholesky factor
    of M_0(y). Fed the same measured positions for 50 periods (the loop open: nothing feeds
    back through a plant), ADRC's torque commands and GPIO states from both paths agree to the
    rounding of the products, whose bound for a backward-stable solve is n ε κ(M_0) relative,
    κ(M_0) the condition number of M_0 at the measured positions (Pinocchio's CRBA): measured
    7e-16 and 5e-16 against bounds of 6e-12 and 4.5e-10 (κ = 2.2e3 and 1.3e5)."""

    path = chains.write_urdf(tmp_path / "c.urdf", n, kind, prismatic_every=every)
    s = build(Case(robot=str(path), scheme="adrc", scenario="nominal", duration=0.1, compute_xi=False))
    ys = sim.initial_state(s.robot, s.scenario, "rest")[:n] + 0.05 * np.cumsum(rng.standard_normal((50, n)), 0) / 7
    runs = {}
    for mode, threshold in (("recursive", 2), ("dense", 10**9)):
        monkeypatch.setattr(_kernels, "RECURSIVE_ALPHA0_MIN", threshold)
        loop = ControlLoop(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt)
        assert loop._run.model.recursive_alpha0 == (mode == "recursive")
        loop.reset(ys[0])
        cmds = []
        for y in ys:
            loop.step(y)
            cmds.append(loop.tau_cmd)
        runs[mode] = np.array(cmds), loop.estimates
    kappa = max(np.linalg.cond(s.robot.mass_matrix(y)) for y in ys)  # Pinocchio's CRBA
    tol = n * np.finfo(float).eps * kappa
    (ca, za), (cb, zb) = runs["recursive"], runs["dense"]
    assert np.abs(ca - cb).max() <= tol * np.abs(cb).max(), (np.abs(ca - cb).max() / np.abs(cb).max(), tol)
    assert np.abs(za - zb).max() <= tol * np.abs(zb).max(), (np.abs(za - zb).max() / np.abs(zb).max(), tol)
    assert not np.array_equal(ca, cb)  # two different computations, not the same one twice


@pytest.mark.parametrize("n, recursive", [(12, True), (12, False)], ids=["recursions", "dense"])
def test_a_singular_nominal_mass_matrix_stops_either_path(n, recursive, tmp_path, monkeypatch):
    """The last body of the controller's model made massless (mass, first moment and inertia 0):
    M_0(y) is singular (its last row and column vanish). The dense path's Cholesky meets a zero
    pivot, the recursions' ABA a pivot D_n = 0; both stop with the same status."""
    path = chains.write_urdf(tmp_path / "c.urdf", n, "spatial")
    s = build(Case(robot=str(path), scheme="adrc", scenario="nominal", duration=0.1, compute_xi=False))
    monkeypatch.setattr(_kernels, "RECURSIVE_ALPHA0_MIN", 2 if recursive else 10**9)
    loop = ControlLoop(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt)
    assert loop._run.model.recursive_alpha0 == recursive
    km = loop._run.model.nominal
    y = sim.initial_state(s.robot, s.scenario, "rest")[:n]
    loop.reset(y)
    loop.step(y)
    for field in (km.mass, km.lever, km.inertia, km.hcom, km.inertia_o):
        field[-1] = 0.0
    with pytest.raises(ControlLoopStopped, match="nominal mass matrix M0"):
        loop.step(y)
    assert "not positive definite" in loop.status


# ---------------------------------------------------------------------------------------------
# the flat buffers the step's compiled call reads


@pytest.mark.parametrize("robot", ["two-link", "ur5"])
def test_the_generated_period_module_is_what_the_structures_give_today(robot):
    """The compiled step rebuilds the structures from two buffers by generated code; it must be
    regenerated (``python -m flexjoint.simulate.flat``) when a structure's fields change, and it
    is the same for every arm (the fields' types do not depend on the robot)."""
    from flexjoint.simulate import flat

    kw = SPRING if robot != "two-link" else {}
    s = build(Case(robot=robot, scenario="nominal", duration=0.01, compute_xi=False, **kw))
    loop = ControlLoop(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt, chunk=2)
    run = loop._run
    assert flat.source((run.model, run.state, run.log, loop._grid, run.ws)) == flat.GENERATED.read_text(), \
        "regenerate with: python -m flexjoint.simulate.flat"


def test_flatten_keeps_every_array_and_shares_its_memory():
    """The views the Python side keeps are the buffers' memory: a write through a view is in
    the buffer, and every array and scalar came through unchanged."""
    from flexjoint.simulate import flat

    s = build(Case(robot="two-link", scenario="nominal", duration=0.01, compute_xi=False))
    loop = ControlLoop(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt, chunk=2)
    structures = (loop._run.model, loop._run.state, loop._run.log, loop._grid, loop._run.ws)
    f = flat.flatten(structures)
    leaves_a, leaves_b = [], []
    flat._walk(structures, lambda k, v: leaves_a.append(v) or v)
    flat._walk(f.structures, lambda k, v: leaves_b.append(v) or v)
    assert len(leaves_a) == len(leaves_b) > 90
    for a, b in zip(leaves_a, leaves_b):
        if isinstance(a, np.ndarray):
            assert b.dtype == a.dtype and b.shape == a.shape and np.array_equal(a, b, equal_nan=True)
            assert b.base is f.fbuf or b.base is f.ibuf or np.shares_memory(b, f.fbuf) or np.shares_memory(b, f.ibuf)
        else:
            assert type(b) is type(a) and b == a
    f.structures[1].x[0] = 12.5
    assert 12.5 in f.fbuf


def test_the_recursions_are_for_long_chains_and_compiled_laws():
    from flexjoint.simulate.prepare import uses_recursive_alpha0

    m = _kernels.RECURSIVE_ALPHA0_MIN
    assert not uses_recursive_alpha0(7, controllers.LAW_CSMC) and not uses_recursive_alpha0(m - 1, controllers.LAW_CSMC)
    assert uses_recursive_alpha0(m, controllers.LAW_CSMC) and uses_recursive_alpha0(64, controllers.LAW_ADRC)
    assert not uses_recursive_alpha0(64, controllers.LAW_PYTHON)  # a Python law is handed the α_0 matrix
