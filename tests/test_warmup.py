"""The compile helper (flexjoint._warmup) compiles the very specializations a run loads.

A helper that compiled other argument types would cost the second core and save nothing: every
kernel a group compiles must end with the one specialization a run of the closed loop uses.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

import flexjoint
from flexjoint import _kernels, _warmup, controllers, flatness, scenarios
from flexjoint.simulate import loop, simulate


def test_each_group_adds_no_specialization_to_what_a_run_compiled(monkeypatch):
    # a run through the loop's O(n) α0 products (threshold lowered, as for a long chain) and the
    # reverse map of its ξ, then every group in this process
    monkeypatch.setattr(_kernels, "RECURSIVE_ALPHA0_MIN", 2)
    robot = flexjoint.load("two-link")
    res = simulate(robot, controllers.CSMC.from_bandwidth(robot.n), scenarios.paper_scenario(robot, duration=0.01),
                   progress=False)
    assert res.ok and res.xi.shape == (100, 2)
    assert res.xi[1:].max() > 0  # the reverse map ran
    monkeypatch.setattr(_kernels, "RECURSIVE_ALPHA0_MIN", 20)
    _warmup.compile_groups(_warmup.GROUPS)
    # on disk (the helper's process writes there, and a function loaded as a callee of a cached
    # caller never shows in its dispatcher): one version of each for this machine and source. (The
    # ABA and RNEA they call are not checked: a callee compiled into a cached caller has no entry
    # of its own to count.)
    # then a run of the plain body (no O(n) products, no compensation), which the "loop" group
    # compiled on structures built without the flatness map
    res = simulate(robot, controllers.CSMC.from_bandwidth(robot.n), scenarios.paper_scenario(robot, duration=0.01),
                   progress=False)
    assert res.ok
    for f in (_kernels.alpha0_mul_recursive, _kernels.alpha0_inv_mul_recursive, flatness._reverse_batch,
              loop._run_periods, loop._run_periods_plain, flatness._forward_serial):
        assert len(_index_entries(f)) == 1, (f.py_func.__qualname__, _index_entries(f))


def _index_entries(f):
    """The signatures in ``f``'s on-disk cache index that numba would load on this machine."""
    cache = f._cache
    here = tuple(cache._index_key(None, f.targetctx.codegen())[1:])
    return [key[0] for key in cache._cache_file._load_index() if tuple(key[1:]) == here]


def test_unknown_group_is_refused():
    valid = "chain-aba, chain-crba, chain-rnea, chain-jets, closed-jets, loop-calls, loop, flat-map, reverse, stepping"
    with pytest.raises(ValueError, match=f"unknown warm-up group.*valid: {valid}"):
        _warmup.compile_groups(["loop-calls", "everything"])


def test_the_helper_process_runs_and_can_be_turned_off(monkeypatch):
    monkeypatch.delenv("FLEXJOINT_NO_WARMUP", raising=False)
    monkeypatch.setattr(_warmup, "_cores", lambda: 1)
    assert _warmup.start(["loop-calls"]) is None  # one core: the helper would only compete
    monkeypatch.setattr(_warmup, "_cores", lambda: 2)
    proc = _warmup.start(["loop-calls"])
    assert proc is not None and proc.args[:3] == [sys.executable, "-m", "flexjoint._warmup"]
    assert proc.wait(timeout=600) == 0  # compiled (or loaded from this suite's cache) and exited
    monkeypatch.setenv("FLEXJOINT_NO_WARMUP", "1")
    assert _warmup.start(["loop-calls"]) is None
    monkeypatch.delenv("FLEXJOINT_NO_WARMUP")
    assert _warmup.start([]) is None  # nothing to compile: no process


def test_a_failing_helper_exits_non_zero():
    out = subprocess.run([sys.executable, "-m", "flexjoint._warmup", "nope"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode != 0 and "unknown warm-up group" in out.stderr


def test_a_run_waits_for_a_group_the_helper_holds_and_not_for_a_dead_helper(monkeypatch):
    import os
    import signal
    import time

    monkeypatch.delenv("FLEXJOINT_NO_WARMUP", raising=False)
    monkeypatch.setattr(_warmup, "_cores", lambda: 2)
    assert _warmup.wait_for("stepping") is False  # nothing pending: no wait
    # a helper that works: the lock is held from start() on and let go once the group is compiled
    proc = _warmup.start(["stepping"], wait=True)
    assert proc is not None and "--locks" in proc.args
    path = _warmup._PENDING["stepping"]
    import fcntl

    fd = os.open(path, os.O_RDWR)
    try:
        with pytest.raises(BlockingIOError):  # held by the helper right after start()
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    finally:
        os.close(fd)
    assert _warmup.wait_for("stepping") is True
    assert proc.wait(timeout=120) == 0  # it let go when its group was done, then exited
    assert "stepping" not in _warmup._PENDING
    # a stopped helper: the wait ends at its timeout
    proc = _warmup.start(["stepping"], wait=True)
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        t = time.monotonic()
        assert _warmup.wait_for("stepping", timeout=0.5) is True
        assert 0.5 <= time.monotonic() - t < 5
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        os.kill(proc.pid, signal.SIGCONT)
        proc.wait(timeout=30)
    # a helper that died: its locks went with it, the wait returns at once
    proc = _warmup.start(["stepping"], wait=True)
    proc.kill()
    proc.wait(timeout=30)
    t = time.monotonic()
    assert _warmup.wait_for("stepping") is True and time.monotonic() - t < 1


def test_the_compile_plan_shares_what_a_run_needs_between_the_two_cores():
    """This process compiles the loop and a chain's CRBA (and its RNEA when a chain's run starts
    on the reference); the helper first what the first run needs (a chain's ABA, the reverse map
    and that kind's jets, the forward map before them for a start on the reference), then the
    rest. Nothing a run does not need: no chain function for closed forms, no forward map without
    a start on the reference, no jets of a kind no run has."""
    from flexjoint._kernels import CHAIN, PRINTED
    from flexjoint.commands._compile import compile_plan

    assert compile_plan("simulator", ["rest"], [CHAIN]) == (("loop", "chain-crba"), ("chain-aba", "reverse", "chain-jets"))
    assert compile_plan("simulator", ["rest"], [PRINTED]) == (("loop",), ("reverse", "closed-jets"))
    assert compile_plan("simulator", ["reference"], [PRINTED]) == (("loop",), ("flat-map", "reverse", "closed-jets"))
    # reproduce's order: the printed plant first, the two-link later, a printed start on the reference
    here, helper = compile_plan("simulator", ["rest", "rest", "reference"], [PRINTED, CHAIN, PRINTED])
    assert here == ("loop", "chain-crba")
    assert helper == ("reverse", "closed-jets", "chain-aba", "chain-jets", "flat-map")
    assert compile_plan("simulator", ["rest", "reference"], [PRINTED, CHAIN])[0] == ("loop", "chain-crba", "chain-rnea")
    assert compile_plan("flatness map", (), [CHAIN]) == ((), ("chain-jets", "chain-rnea"))
    assert compile_plan("flatness map", (), [PRINTED]) == ((), ("closed-jets",))
    for starts in (["rest"], ["reference", "rest"]):
        here, helper = compile_plan("simulator", starts)
        assert not set(here) & set(helper) and set(here) | set(helper) <= set(_warmup.GROUPS)


def test_the_helpers_maps_are_the_runs_and_call_no_c_function():
    """The helper's reverse and forward maps (and this process's loop) are compiled with the types
    a run calls them with (one compiled version each after both) on batches of no sample (no
    period), so that no C function is resolved by them, in a fresh process: a run resolves the
    ones its robot needs."""
    import numpy as np

    from flexjoint import flatness, load, scenarios
    from flexjoint._kernels import calls
    from flexjoint.simulate import initial_state

    code = ("from flexjoint import _warmup; from flexjoint._kernels import calls; "
            "_warmup.compile_groups(['loop', 'reverse', 'flat-map']); "
            "print(sorted(name for name in calls.FUNCTIONS if calls.resolved(name)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
    _warmup.compile_groups(["reverse", "flat-map"])
    robot = load("paper-printed")
    scenario = scenarios.paper_scenario(robot, duration=0.01)
    x0 = initial_state(robot, scenario, "reference")  # the forward map, as a run's start
    t = np.arange(3) * 1e-3
    smp = scenario.sample(t, robot, plant=False)
    flatness.reverse(robot, np.tile(x0, (3, 1)), np.ones((3, 2)), np.moveaxis(smp.d1_jets, 0, 1), smp.d2,
                     plant=scenario.true_plant(robot), t=t)  # the reverse map, as a run's ξ
    assert len(flatness._reverse_batch.signatures) == 1 and len(flatness._forward_serial.signatures) == 1
    assert calls.resolved("closed-jets")  # the run's resolve, before its maps ran