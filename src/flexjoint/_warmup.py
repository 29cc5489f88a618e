"""The second core during a first compile: a helper process that compiles what a run needs.

numba compiles one function at a time (its compiler lock is process-wide), so a first run on an
empty cache (:mod:`flexjoint._numba_cache`) compiles on one core while the other waits. A command
that is about to run the closed loop on an empty cache (``flexjoint simulate``, ``sweep``,
``reproduce``: :mod:`flexjoint.commands._compile`) splits the work in two: the command's own
process compiles the loop first (the ``"loop"`` group: the longest compile, built on structures
that need no flatness map), while :func:`start` runs ``python -m flexjoint._warmup GROUP …`` in
the background for the rest — the reverse map its ξ needs, and the flatness map when a run starts
on the reference (a start at rest needs no compiled code). The helper compiles with the argument
*types* the run uses (robot-independent: every kernel model has one numba type) and numba writes
the code to the on-disk cache, where the run's process finds it (numba reads the cache index at
each compile).

When the run's process gets to a group the helper is still compiling, it waits for it
(:func:`wait_for`, called where the run first needs the group) instead of compiling it a second
time on the same two cores: the helper holds one ``flock`` per group from the moment it is started
and lets go of each when that group is compiled. A helper that fails or is killed lets go of all
of them with its last file descriptor, and the run then compiles what it needs itself, exactly as
without the helper — so results never depend on the helper, only the time of a first run does.
The helper is stopped when the process that started it exits (a process killed outright leaves it
to finish its groups, a minute at most, and exit). The test session starts a helper that nobody
waits for (its groups then only save the suite's later tests their compile).

Groups (:data:`GROUPS`):

``"chain-aba"``, ``"chain-crba"``, ``"chain-rnea"``, ``"chain-jets"``, ``"closed-jets"``
    The C functions every compiled caller reaches by address
    (:func:`flexjoint._kernels.calls.resolve`, :data:`CALL_GROUPS`): the chain's ABA (the
    loop's plant, the reverse map), CRBA (the loop's ``M_0``), RNEA (the forward map, the O(n)
    α0 products), the jets of a chain's and of a closed form's ID (both flatness maps). A run
    compiles those it needs and the helper does not have (:func:`resolve_calls`), after the
    compiled code that calls them.
``"loop-calls"``
    ``alpha0_mul_recursive`` and ``alpha0_inv_mul_recursive`` with the loop's argument types
    (and the ABA and RNEA they call): the full loop body's calls (long chains).
``"loop"``
    The plain loop body (:data:`flexjoint.simulate.loop._run_periods_plain`), what a run without
    the O(n) α0 products or the model compensation takes, on a run's structures built from a given
    state (nothing evaluates the flatness map), called over no period (no C function is called).
``"flat-map"``
    The forward flatness map of a run's start on the reference
    (:func:`flexjoint.simulate.initial_state` ``"reference"``), on a batch of no sample.
``"reverse"``
    The batched reverse flatness map (:func:`flexjoint.flatness.reverse`), what a run's ξ uses,
    on a batch of no sample.
``"stepping"``
    A period-at-a-time :class:`flexjoint.control_loop.ControlLoop` on the printed plant, driven
    both by flexjoint's own plant and by a plant outside the compiled loop (the test suite's
    warm-up: this compiles the full loop body, in the helper).
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys

__all__ = ["GROUPS", "CALL_GROUPS", "compile_groups", "start", "pending", "wait_for", "resolve_calls", "main"]

#: The C functions' groups: :data:`flexjoint._kernels.calls.FUNCTIONS`' name → group.
CALL_GROUPS = {"aba": "chain-aba", "crba": "chain-crba", "rnea": "chain-rnea", "jets": "chain-jets",
               "closed-jets": "closed-jets"}
#: The groups :func:`compile_groups` knows, in the order a run needs them.
GROUPS = (*CALL_GROUPS.values(), "loop-calls", "loop", "flat-map", "reverse", "stepping")


def _call_group(name: str):
    def group() -> None:
        from ._kernels import calls  # lazy: a group runs in the helper only

        calls.resolve(name)

    return group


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


def _loop() -> None:
    import numpy as np  # lazy: a group runs in the helper only

    from . import controllers, load, scenarios  # lazy: a group runs in the helper only
    from .simulate import drivers, loop, prepare  # lazy: a group runs in the helper only

    # a run's structures built from a given state (x0), so that nothing here evaluates the
    # flatness map: the process can compile the loop while the helper compiles that map
    robot = load("two-link")
    scenario = scenarios.paper_scenario(robot, duration=1e-3)
    controller = controllers.CSMC.from_bandwidth(robot.n)
    opts = prepare._options(1, 1, 0.0, 0.0, np.inf, None, "stop", 1, False, False)
    run = prepare._prepare(robot, controller, scenario, None, None, None, np.zeros(4 * robot.n),
                           "rest", 0, opts)
    loop.compile_body(run.model, run.state, run.log, drivers._grid(run, 1), run.ws)


def _flat_map() -> None:
    import numpy as np  # lazy: a group runs in the helper only

    from . import flatness, load  # lazy: a group runs in the helper only

    # the map a start on the reference evaluates (flexjoint.simulate.initial_state; "rest" needs
    # none), with explicit parameters as there, on no sample: no C function is called
    robot = load("two-link")
    flatness.forward(robot, np.zeros((0, 5, robot.n)), params=flatness.parameters_of(robot))


def _reverse() -> None:
    import numpy as np  # lazy: a group runs in the helper only

    from . import flatness, load, scenarios  # lazy: a group runs in the helper only

    robot = load("two-link")
    n, rows = robot.n, 3
    scenario = scenarios.paper_scenario(robot, duration=0.01)
    t = np.arange(rows) * 1e-3
    smp = scenario.sample(t, robot, plant=False)
    x = np.zeros((rows, 4 * n))
    tau = np.ones((rows, n))
    d1j = np.moveaxis(smp.d1_jets, 0, 1)
    p = flatness.parameters_of(scenario.true_plant(robot), t)  # what a run's reverse(plant=, t=) evaluates
    # on no sample: no C function is called (a run resolves those it needs)
    params = flatness.FlatParameters(K=p.K[:0], J=p.J[:0], B=p.B, s=p.s[:0])
    flatness.reverse(robot, x[:0], tau[:0], d1j[:0], smp.d2[:0], params=params)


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


_GROUP_FUNCTIONS = {**{g: _call_group(name) for name, g in CALL_GROUPS.items()}, "loop-calls": _loop_calls,
                    "loop": _loop, "flat-map": _flat_map, "reverse": _reverse, "stepping": _stepping}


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


#: group → the lock file the running helper holds until it has compiled that group
#: (:func:`wait_for`); empty when no helper was started with ``wait=True``
_PENDING: dict[str, str] = {}


def start(groups, wait: bool = False) -> subprocess.Popen | None:
    """Start the helper that compiles ``groups`` in the background; ``None`` when it cannot start,
    when this process has a single core (the helper would only compete with the run) or when
    ``FLEXJOINT_NO_WARMUP`` is set. The helper is terminated when this process exits.

    With ``wait``, :func:`wait_for` then waits for a group the helper has not finished instead of
    letting this process compile it again: the helper holds one lock per group (an ``flock``
    taken here and handed over with the file descriptor, so it is held from this instant) and
    lets go of it when the group is compiled, or when it exits for any reason.
    """
    if os.environ.get("FLEXJOINT_NO_WARMUP") or not groups or _cores() < 2:
        return None
    locks = _take_locks(groups) if wait else {}
    fds = [fd for fd, _ in locks.values()]
    args = [sys.executable, "-m", "flexjoint._warmup", *groups]
    if locks:
        args[3:3] = ["--locks", ",".join(str(locks[g][0]) for g in groups)]
    try:
        proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, pass_fds=fds,
                                start_new_session=True)  # Ctrl-C at the terminal is for the run, not for it
    except (OSError, ValueError):  # no usable interpreter to start (an embedded or frozen Python)
        proc = None
    for fd in fds:
        os.close(fd)  # the helper's copy holds the lock now (or, if it did not start, nobody)
    if proc is None:
        return None
    _PENDING.update({g: path for g, (_, path) in locks.items()})
    atexit.register(_stop, proc)
    return proc


def _take_locks(groups) -> dict[str, tuple[int, str]]:
    """An exclusive ``flock`` per group on a fresh file: group → (descriptor, path); empty where
    the platform has no ``flock``."""
    try:
        import fcntl
        import tempfile
    except ImportError:
        return {}
    folder = tempfile.mkdtemp(prefix="flexjoint-warmup-")
    atexit.register(_remove, folder)
    locks = {}
    for g in groups:
        path = os.path.join(folder, g + ".lock")
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o600)
        fcntl.flock(fd, fcntl.LOCK_EX)
        locks[g] = (fd, path)
    return locks


def _remove(folder: str) -> None:
    import shutil

    shutil.rmtree(folder, ignore_errors=True)


def pending(group: str) -> bool:
    """Whether a helper started with ``wait=True`` has ``group`` to compile and this process has
    not waited for it yet (:func:`wait_for`)."""
    return group in _PENDING


def wait_for(group: str, timeout: float = 600.0) -> bool:
    """Before this process needs ``group``'s compiled code: wait (at most ``timeout`` s) until the
    helper started with ``wait=True`` has compiled it, so that this process loads it from the
    on-disk cache instead of compiling it too. Returns at once when no helper has that group
    pending; returns whether it waited. A helper that died has let go of its locks."""
    path = _PENDING.pop(group, None)
    if path is None:
        return False
    import fcntl
    import time

    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return False
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return True
            except BlockingIOError:
                if time.monotonic() > deadline:
                    return True
                time.sleep(0.05)
    finally:
        os.close(fd)


def resolve_calls(*names: str) -> None:
    """The C functions ``names`` (:data:`flexjoint._kernels.calls.FUNCTIONS`) before this process
    calls them: first, here, those no helper has pending, then each of the helper's once it has
    compiled it (:func:`wait_for`; loaded from the cache). A caller compiles its own code first
    (a call over no sample or period), so that this process and the helper share the work."""
    from ._kernels import calls  # lazy: the kernels are not needed at CLI start-up

    if not names or calls.resolved(*names):
        return
    here = [name for name in names if not pending(CALL_GROUPS[name])]
    if here:
        calls.resolve(*here)
    for name in names:
        wait_for(CALL_GROUPS[name])
        calls.resolve(name)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


def main(argv=None) -> int:
    """``python -m flexjoint._warmup [--locks FD,FD,…] GROUP …``: compile the groups in order,
    closing each group's lock descriptor (one per group, in order) once it is compiled."""
    import warnings  # lazy: a group runs in the helper only

    warnings.simplefilter("ignore")  # nobody reads the helper's output
    args = list(sys.argv[1:] if argv is None else argv)
    fds: list[str] = []
    if args[:1] == ["--locks"]:
        fds, args = args[1].split(","), args[2:]
    for k, g in enumerate(args):
        compile_groups([g])
        if k < len(fds):
            os.close(int(fds[k]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
