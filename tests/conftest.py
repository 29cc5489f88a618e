"""Shared fixtures: the built-in robots and a few example-robot-data arms (session-scoped).

A robot holds one scratch Pinocchio ``data``; tests run in one thread, so sharing is safe.

On an empty numba cache (a fresh clone) the session starts flexjoint's compile helper
(:mod:`flexjoint._warmup`) on the second core: while the first tests compile the closed loop (the
first module's fixture is a run), it compiles what later tests load, in the order they need it
(the reverse map of a run's ξ, the flatness map, the loop's O(n) α0 calls, the period-at-a-time
stepping), and not the loop itself, which the session's own process is already compiling.
Results do not depend on it (a test that gets to a function first compiles it itself);
``FLEXJOINT_NO_WARMUP=1`` turns it off.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexjoint

#: Spring–motor values for example-robot-data arms, which carry none.
ERD_SPRING = {"stiffness": 1000.0, "motor_inertia": 0.5, "motor_damping": 1.0}
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


def pytest_sessionstart(session: pytest.Session) -> None:
    from flexjoint import _warmup
    from flexjoint.commands._compile import needs_compile

    if needs_compile("simulator"):
        _warmup.start(("reverse", "flat-map", "loop-calls", "stepping"))


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: every random test state is reproducible."""
    return np.random.default_rng(20240602)


@pytest.fixture(scope="session")
def two_link() -> flexjoint.FlexibleJointRobot:
    """The packaged physical two-link arm on Pinocchio (``flexjoint.load()``)."""
    return flexjoint.load()


@pytest.fixture(scope="session")
def two_link_cf() -> flexjoint.FlexibleJointRobot:
    """The physical two-link arm in closed form."""
    return flexjoint.load("two-link-closed-form")


@pytest.fixture(scope="session")
def printed() -> flexjoint.FlexibleJointRobot:
    """The paper's Section 4 plant exactly as printed."""
    return flexjoint.load("paper-printed")


@pytest.fixture(scope="session")
def ur5() -> flexjoint.FlexibleJointRobot:
    return flexjoint.load("ur5", **ERD_SPRING)


@pytest.fixture(scope="session")
def panda() -> flexjoint.FlexibleJointRobot:
    """Panda with both finger joints locked (7 arm joints)."""
    return flexjoint.load("panda", lock=PANDA_FINGERS, **ERD_SPRING)


@pytest.fixture(scope="session")
def erd_spring() -> dict[str, float]:
    """Spring–motor keyword arguments for example-robot-data arms (:data:`ERD_SPRING`)."""
    return dict(ERD_SPRING)


@pytest.fixture(scope="session")
def panda_fingers() -> tuple[str, str]:
    """The panda's two finger joints, to lock."""
    return PANDA_FINGERS
