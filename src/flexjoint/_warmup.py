"""The second core during a first compile: a helper process that compiles what a run needs later.

numba compiles one function at a time (its compiler lock is process-wide), so a first run on an
empty cache (:mod:`flexjoint._numba_cache`) compiles on one core while the other waits. Some of
what a run compiles does not depend on what comes before it: the closed loop's O(n) α0
products (an ABA and an RNEA of their own, called by the loop for long chains) and the reverse
flatness map of the true ξ after the run. :func:`start` runs ``python -m flexjoint._warmup
GROUP …`` in the background; the helper compiles those groups with the argument *types* the run
uses (robot-independent: every kernel model has one numba type) and numba writes them to the
on-disk cache, where the run's own process finds them when it gets there (numba reads the cache
index at each compile). The run's process never waits for the helper: if it gets to a function
first it compiles it itself, exactly as without the helper, so results do not depend on the
helper at all — only the time of a first run does. The helper is stopped when the process that
started it exits (a process killed outright leaves it to finish its groups, a minute at most, and
exit).

Groups (:data:`GROUPS`):

``"loop-calls"``
    ``alpha0_mul_recursive`` and ``alpha0_inv_mul_recursive`` with the loop's argument types
    (and the ABA and RNEA they call).
``"reverse"``
    The batched reverse flatness map (:func:`flexjoint.flatness.reverse`), what a run's ξ uses.
``"stepping"``
    A period-at-a-time :class:`flexjoint.control_loop.ControlLoop` on the printed plant, driven
    both by flexjoint's own plant and by a plant outside the compiled loop (the test suite's
    warm-up: this compiles the loop again, in the helper).
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys

__all__ = ["GROUPS", "compile_groups", "start", "main"]

#: The groups :func:`compile_groups` knows, in the order a run needs them.
GROUPS = ("loop-calls", "reverse", "stepping")


def _loop_calls() -> None:
    import numpy as np  # lazy: a group runs in the helper only

    from . import _kernels as _k  # lazy: a group runs in the helper only
    from . import load  # lazy: a group runs in the helper only
    from .simulate import structures  # lazy: a group runs in the helper only
    from .simulate.prepare import private_kernel_model  # lazy: a group runs in the helper only

    robot = load("two-link")
    n, nb = robot.n, robot.links.n_bodies
    km = private_kernel_model(robot)  # what the loop's model holds
    ws = structures.workspace(n, nb, 9)
    K0, J0 = np.array(robot.K, dtype=float), np.array(robot.J, dtype=float)
    ws.y[:] = 0.1
    with_gravity = False  # the loop passes `not with_gravity`, a plain bool
    _k.alpha0_inv_mul_recursive(km, ws.y, ws.zero_d2, ws.ones, with_gravity, ws.aba, K0, J0, ws.v, ws.tmp)
    _k.alpha0_mul_recursive(km, ws.y, ws.zero_d2, ws.ones, with_gravity, ws.aba, K0, J0, ws.tmp, ws.u)


def _reverse() -> None:
    import numpy as np  # lazy: a group runs in the helper only

    from . import flatness, load, scenarios  # lazy: a group runs in the helper only

    robot = load("two-link")
    n, rows = robot.n, 3
    scenario = scenarios.paper_scenario(robot, duration=0.01)
    t = np.arange(rows) * 1e-3
    smp = scenario.sample(t, robot, plant=False)
    x = np.zeros((rows, 4 * n))
    x[:, 2 * n:3 * n] = 0.1
    tau = np.ones((rows, n))
    d1j = np.moveaxis(smp.d1_jets, 0, 1)
    flatness.reverse(robot, x, tau, d1j, smp.d2, plant=scenario.true_plant(robot), t=t)


def _stepping() -> None:
    import numpy as np  # lazy: a group runs in the helper only

    from . import controllers, load, scenarios  # lazy: a group runs in the helper only
    from .control_loop import ControlLoop, FlexjointPlant  # lazy: a group runs in the helper only
    from .simulate import initial_state, simulate  # lazy: a group runs in the helper only

    robot = load("paper-printed")
    scenario = scenarios.paper_scenario(robot, duration=0.002)
    controller = controllers.CSMC.from_bandwidth(robot.n)
    loop = ControlLoop(robot, controller, scenario)
    plant = FlexjointPlant(robot, scenario)
    y = plant.reset(initial_state(robot, scenario, "rest"))
    loop.reset(y)
    for _ in range(3):
        y = plant.step(np.asarray(loop.step(y)))
    simulate(robot, controller, scenario, plant=FlexjointPlant(robot, scenario), progress=False)


_GROUP_FUNCTIONS = {"loop-calls": _loop_calls, "reverse": _reverse, "stepping": _stepping}


def compile_groups(groups) -> None:
    """Compile ``groups`` (names from :data:`GROUPS`) in this process, in the given order."""
    unknown = [g for g in groups if g not in _GROUP_FUNCTIONS]
    if unknown:
        raise ValueError(f"unknown warm-up group(s) {unknown}; valid: {', '.join(GROUPS)}")
    for g in groups:
        _GROUP_FUNCTIONS[g]()


def _cores() -> int:
    """The cores this process may run on (its affinity where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def start(groups) -> subprocess.Popen | None:
    """Start the helper that compiles ``groups`` in the background; ``None`` when it cannot start,
    when this process has a single core (the helper would only compete with the run) or when
    ``FLEXJOINT_NO_WARMUP`` is set. The helper is terminated when this process exits."""
    if os.environ.get("FLEXJOINT_NO_WARMUP") or not groups or _cores() < 2:
        return None
    try:
        proc = subprocess.Popen([sys.executable, "-m", "flexjoint._warmup", *groups],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)  # Ctrl-C at the terminal is for the run, not for it
    except (OSError, ValueError):  # no usable interpreter to start (an embedded or frozen Python)
        return None
    atexit.register(_stop, proc)
    return proc


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


def main(argv=None) -> int:
    import warnings  # lazy: a group runs in the helper only

    warnings.simplefilter("ignore")  # nobody reads the helper's output
    compile_groups(sys.argv[1:] if argv is None else argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
