"""Ensembles (``flexjoint.simulate.simulate_many``): N closed loops in one compiled call per chunk.

Each member must equal its single :func:`~flexjoint.simulate.simulate` run: the same loop code
runs on the same signals, so the numbers agree to rounding (1e-12 relative; in practice bit for
bit, the worker threads change no arithmetic). Plants: the paper's printed two-link
(``"paper-printed"``) and the physical two-link on Pinocchio (``flexjoint.load()``).
"""

from __future__ import annotations

import numpy as np
import pytest

from flexjoint import controllers as ctl
from flexjoint import metrics as mt
from flexjoint import scenarios
from flexjoint.errors import InvalidArgument, InvalidArgumentType
from flexjoint.simulate import Member, simulate, simulate_many

KEYS = ("t", "q", "dq", "theta", "dtheta", "tau_cmd", "tau", "estimates", "S", "tau_v", "ref", "xi",
        "torque_variation", "torque_variation_end")


def _members(robot):
    """Different laws, observers, scenarios (parameter errors), starts and noise seeds."""
    paper = scenarios.paper_scenario(robot, duration=0.6)
    nominal = scenarios.nominal_scenario(robot, duration=0.4)
    relative = scenarios.paper_scenario(robot, duration=0.5, variation="relative", disturbance_scale=2.0)
    return [
        Member(ctl.CSMC.from_bandwidth(2), paper),
        Member(ctl.ADRC.from_bandwidth(2), paper, start="reference"),
        Member(ctl.CSMC.from_bandwidth(2, omega_o=60.0, anti_windup="clamp"), relative, seed=4),
        Member(ctl.BLSMC.from_bandwidth(2), nominal),
        Member(ctl.CSMC.from_bandwidth(2, compensation="model"), paper, duration=0.3),
        Member(ctl.SMC.from_bandwidth(2), relative,
               observer=ctl.SMC.from_bandwidth(2).make_observer(2, 1e-4, "euler")),
    ]


@pytest.mark.slow  # the prange ensemble kernel compiles for ≈ 30 s on a fresh clone
@pytest.mark.parametrize("plant", ["printed", "two_link"])
def test_members_equal_their_single_runs(plant, request):
    robot = request.getfixturevalue(plant)
    members = _members(robot)
    kw = dict(log_every=3, noise_std=1e-6, chunk=1500)  # chunks end inside members' runs
    many = simulate_many(robot, members, **kw)
    assert len(many) == len(members)
    for b, (m, res) in enumerate(zip(members, many)):
        single = simulate(robot, m.controller, m.scenario, observer=m.observer, x0=m.x0, start=m.start,
                          seed=m.seed, duration=m.duration, **kw)
        assert res.status == single.status == "ok", (b, res.status)
        for key in KEYS:
            a, s = getattr(res, key), getattr(single, key)
            assert a.shape == s.shape, (b, key)
            np.testing.assert_allclose(a, s, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(s).max()),
                                       err_msg=f"member {b}: {key}")
        assert res.meta["steps_done"] == single.meta["steps_done"]
        np.testing.assert_allclose(mt.chattering(res), mt.chattering(single), rtol=1e-12)
    # members differ (the test is not comparing one run with itself)
    assert not np.allclose(many[0].q[:100], many[1].q[:100])


@pytest.mark.slow  # runs the prange ensemble kernel (its compile is the cost)
def test_a_member_that_stops_leaves_the_others_running(printed):
    good = scenarios.nominal_scenario(printed, duration=0.5)
    res = simulate_many(printed, [Member(ctl.CSMC.from_bandwidth(2), good),
                                  Member(ctl.CSMC.from_bandwidth(2), good,
                                         x0=np.array([0, 0, 0, 0, 0, 0, 5.0, 0]))],
                        state_bound=1.0, chunk=700)
    single = simulate(printed, ctl.CSMC.from_bandwidth(2), good, state_bound=1.0, chunk=700)
    assert res[0].status == single.status
    assert res[0].meta["steps_done"] == single.meta["steps_done"]
    np.testing.assert_array_equal(res[0].q, single.q)
    # the second member starts with θ̇1 = 5 rad/s beyond the bound: it stops after one period
    assert res[1].status.startswith("diverged at t = 0.0001 s: dtheta[joint1]")
    assert res[1].meta["steps_done"] == 1 and res[1].t.size == 1


def test_members_are_validated_before_any_work(printed):
    sc = scenarios.nominal_scenario(printed, duration=0.01)

    class PythonLaw(ctl.Controller):
        observer_gains = ctl.CSMC.from_bandwidth(2).observer_gains

        def compute(self, t, y, ref_jets, z, alpha0, state):
            return np.zeros(2)

    with pytest.raises(InvalidArgument, match=r"members\[1\]\.controller: .*Python"):
        simulate_many(printed, [Member(ctl.CSMC.from_bandwidth(2), sc), Member(PythonLaw(), sc)])
    with pytest.raises(InvalidArgument, match=r"members\[0\]\.controller: .*n = 3"):
        simulate_many(printed, [Member(ctl.CSMC.from_bandwidth(3), sc)])
    with pytest.raises(InvalidArgument, match=r"members\[0\]\.x0"):
        simulate_many(printed, [Member(ctl.CSMC.from_bandwidth(2), sc, x0=np.zeros(3))])
    with pytest.raises(InvalidArgumentType, match=r"members\[0\]"):
        simulate_many(printed, [(ctl.CSMC.from_bandwidth(2), sc)])
    with pytest.raises(InvalidArgument, match="members"):
        simulate_many(printed, [])
    with pytest.raises(InvalidArgumentType, match="robot"):
        simulate_many("two-link", [Member(ctl.CSMC.from_bandwidth(2), sc)])
    with pytest.raises(InvalidArgument, match="log_every"):
        simulate_many(printed, [Member(ctl.CSMC.from_bandwidth(2), sc)], log_every=1.5)
