"""Generated serial chains (flexjoint.chains): valid URDFs, physical inertias, SPD mass matrices,
parallel (planar) vs non-parallel (spatial) axes, the spring–motor extension, and the numeric
flatness map round trip on them."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import flexjoint
from flexjoint import chains, flatness
from flexjoint.scenarios import effort_limits, joint_limits

CASES = [("planar", 5, None), ("spatial", 6, None), ("spatial", 7, 3), ("planar", 4, 2)]


def _model(n, kind, prismatic_every=None, **kw):
    return pin.buildModelFromXML(chains.generate_urdf(n, kind, prismatic_every=prismatic_every, **kw))


@pytest.mark.parametrize("kind,n,every", CASES)
def test_urdf_loads_in_pinocchio(kind, n, every):
    model = _model(n, kind, every)
    assert model.nq == model.nv == n and model.njoints == n + 1
    types = [model.joints[j].shortname() for j in range(1, n + 1)]
    # Pinocchio short names: JointModelR{X,Y,Z} / RevoluteUnaligned, JointModelP{X,Y,Z} / PrismaticUnaligned
    n_prismatic = sum(t.startswith("JointModelP") for t in types)
    assert n_prismatic == (0 if every is None else n // every)
    assert all(t.startswith(("JointModelR", "JointModelP")) for t in types)


@pytest.mark.parametrize("kind,n,every", CASES)
def test_inertias_physically_valid(kind, n, every):
    model = _model(n, kind, every, mass=[0.5 + 0.1 * i for i in range(n)])
    for j in range(1, n + 1):
        Y: pin.Inertia = model.inertias[j]
        assert Y.mass > 0
        I = np.asarray(Y.inertia)  # about the centre of mass
        assert np.allclose(I, I.T)
        w = np.linalg.eigvalsh(I)
        assert w[0] > 0 and w[0] + w[1] >= w[2] * (1 - 1e-12)
        assert chains.inertia_is_physical(I)
        # the 6x6 spatial inertia about the joint frame is positive definite too
        assert np.linalg.eigvalsh(Y.matrix())[0] > 0
    assert np.allclose([model.inertias[j].mass for j in range(1, n + 1)], [0.5 + 0.1 * i for i in range(n)])


def test_rod_inertia_and_validity_checks():
    I = chains.rod_inertia(2.0, 0.5, 0.05, direction=2)
    assert np.allclose(np.diag(I), [2 * (3 * 0.05**2 + 0.25) / 12] * 2 + [0.5 * 2 * 0.05**2])
    assert chains.inertia_is_physical(I)
    assert not chains.inertia_is_physical(np.diag([1.0, 1.0, 3.0]))  # triangle inequality fails
    assert not chains.inertia_is_physical(np.diag([1.0, -1.0, 1.0]))
    assert not chains.inertia_is_physical(np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]]))  # not symmetric
    with pytest.raises(ValueError, match="positive"):
        chains.rod_inertia(0.0, 1.0, 0.1)


@pytest.mark.parametrize("kind,n,every", CASES)
def test_mass_matrix_spd(kind, n, every, rng):
    robot = chains.load_chain(n, kind, prismatic_every=every)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        M = robot.mass_matrix(q)
        assert np.allclose(M, M.T, atol=1e-12 * np.abs(M).max())
        assert np.linalg.eigvalsh(M)[0] > 0


def test_planar_axes_parallel_spatial_not(rng):
    n = 8
    for q in (None, rng.uniform(-np.pi, np.pi, n)):
        planar = chains.joint_axes_world(_model(n, "planar"), q)
        assert np.allclose(np.abs(planar @ planar[0]), 1.0, atol=1e-12)
        spatial = chains.joint_axes_world(_model(n, "spatial"), q)
        for a, b in zip(spatial[:-1], spatial[1:]):
            assert np.linalg.norm(np.cross(a, b)) > 0.5  # consecutive axes far from parallel
        # and not all parallel to one plane's normal either: the axes span 3-D
        assert np.linalg.matrix_rank(spatial, tol=1e-3) == 3
    # planar prismatic joints slide in the plane (perpendicular to the revolute axes)
    axes = chains.joint_axes_world(_model(6, "planar", 2))
    assert np.allclose(axes[1::2] @ axes[0], 0.0, atol=1e-12)


def test_planar_chain_moves_in_its_plane(rng):
    model = _model(5, "planar", 2)
    data = model.createData()
    pin.forwardKinematics(model, data, rng.uniform(-1, 1, 5))
    assert np.allclose([data.oMi[j].translation[1] for j in range(1, 6)], 0.0, atol=1e-12)


def test_spring_motor_extension_roundtrip(tmp_path):
    K = [100.0 + i for i in range(4)]
    path = chains.write_urdf(tmp_path, 4, "spatial", stiffness=K, motor_inertia=0.2, motor_damping=[0, 1, 2, 3],
                             gravity=3.5)
    assert path.name == "spatial_chain_4.urdf" and path.exists()
    robot = flexjoint.load(path)  # no keyword: everything comes from the URDF
    assert robot.n == 4 and robot.name == "spatial_chain_4"
    assert np.allclose(robot.K, K) and np.allclose(robot.J, 0.2) and np.allclose(robot.B, [0, 1, 2, 3])
    assert np.allclose(robot.links.model.gravity.linear, [0, 0, -3.5])
    robot2 = chains.load_chain(4, "spatial", stiffness=K, motor_inertia=0.2, motor_damping=[0, 1, 2, 3],
                               gravity=3.5)
    assert np.allclose(robot2.mass_matrix(np.ones(4)), robot.mass_matrix(np.ones(4)))


def test_joint_limits_and_efforts_reach_the_model():
    """joint_limit and effort land in Pinocchio's limits (revolute ±joint_limit, prismatic ±L/2) and
    in the arm scenario's torque limits (the URDF's efforts)."""
    lim, eff = [0.5, 1.0, 1.5, 2.0], [10.0, 20.0, 30.0, 40.0]
    model = _model(4, "spatial", prismatic_every=4, link_length=0.2, joint_limit=lim, effort=eff)
    assert np.allclose(model.upperPositionLimit[:3], lim[:3]) and np.allclose(model.lowerPositionLimit[:3], [-0.5, -1, -1.5])
    assert np.allclose(model.upperPositionLimit[3], 0.1)  # prismatic: half its link
    assert np.allclose(model.effortLimit, eff)
    robot = chains.load_chain(4, "planar", joint_limit=0.25, effort=eff)
    assert np.allclose(effort_limits(robot), eff) and np.allclose(joint_limits(robot)[1], 0.25)
    with pytest.raises(ValueError, match="positive"):
        chains.generate_urdf(3, "planar", effort=0.0)


def test_seed_and_determinism():
    assert chains.generate_urdf(5, "spatial", seed=3) == chains.generate_urdf(5, "spatial", seed=3)
    assert chains.generate_urdf(5, "spatial", seed=3) != chains.generate_urdf(5, "spatial", seed=4)
    # planar chains are exactly planar whatever the seed
    assert chains.generate_urdf(5, "planar", seed=3) == chains.generate_urdf(5, "planar", seed=4)


@pytest.mark.parametrize(
    "kwargs,match",
    [({"n": 0}, "n must be"), ({"n": 2.5}, "n must be"), ({"kind": "tree"}, "kind must be"),
     ({"stiffness": [1.0, 2.0]}, "length n = 3"), ({"mass": -1.0}, "positive"),
     ({"motor_damping": -0.1}, "non-negative"), ({"prismatic_every": 0}, "prismatic_every"),
     ({"rpy_jitter": 1.0}, "rpy_jitter")],
)
def test_bad_input(kwargs, match):
    args = {"n": 3, "kind": "spatial"}
    args.update(kwargs)
    n, kind = args.pop("n"), args.pop("kind")
    with pytest.raises(ValueError, match=match):
        chains.generate_urdf(n, kind, **args)


@pytest.mark.parametrize("kind,n,every", CASES + [("spatial", 16, None)])
def test_flatness_roundtrip_on_generated_chain(kind, n, every, rng):
    robot = chains.load_chain(n, kind, prismatic_every=every, stiffness=200.0, motor_inertia=0.3)
    N = 8
    jets = rng.uniform(-1.0, 1.0, (N, 5, n))
    fw = flatness.forward(robot, jets)
    x = np.concatenate([jets[:, 0], jets[:, 1], fw.theta, fw.dtheta], axis=1)
    rv = flatness.reverse(robot, x, fw.tau)
    # Orders 0, 1 pass through x unchanged. Order k = 2, 3, 4 is recovered as M⁻¹ applied to a
    # difference of terms of size S_k (K θ, K θ̇, (K/J) τ), so its error is a few roundings of
    # S_k per joint of the recursion: 64·n·eps·S_k (measured ≤ 50·eps·S_4 on these chains).
    assert np.array_equal(rv.jets[:, :2], jets[:, :2])
    minv = max(np.linalg.norm(np.linalg.inv(robot.mass_matrix(q)), 2) for q in jets[:, 0])
    big = {2: robot.K.max() * np.abs(fw.theta).max(), 3: robot.K.max() * np.abs(fw.dtheta).max(),
           4: robot.K.max() / robot.J.min() * np.abs(fw.tau).max()}
    for k, size in big.items():
        tol = 64 * n * np.finfo(float).eps * minv * size
        assert np.abs(rv.jets[:, k] - jets[:, k]).max() <= tol, (k, tol)
    # single-sample path agrees with the batch
    one = flatness.forward(robot, jets[3])
    assert np.allclose(one.tau, fw.tau[3], rtol=1e-12, atol=1e-12 * np.abs(fw.tau).max())


def test_elastic_frequencies_and_stiffness_scaling():
    robot = chains.load_chain(6, "spatial")
    w = chains.elastic_frequencies(robot)
    assert w.shape == (12,) and np.all(np.diff(w) >= 0)
    assert np.allclose(w[:6], 0.0, atol=1e-6 * w[-1])  # the rigid-body modes
    K = chains.spring_mode_stiffness(robot, 15.0)
    scaled = chains.load_chain(6, "spatial", stiffness=K)
    assert np.isclose(chains.elastic_frequencies(scaled)[-1], 15.0, rtol=1e-9)
    with pytest.raises(ValueError, match="omega_max"):
        chains.spring_mode_stiffness(robot, 0.0)
