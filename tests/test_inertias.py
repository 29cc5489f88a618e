"""Link inertias that break the triangle inequality (CAD exports): measured, warned about, repaired
to the nearest physical inertia, or refused (:mod:`flexjoint.inertias`, ``inertia=`` of
:func:`flexjoint.load`, ``--inertia``).

The repair is checked against what it claims, independently of how it is computed: the result is
physical; it is the Frobenius-nearest physical inertia (the projection onto a closed convex set
is characterized by ⟨I − P, X − P⟩ ≤ 0 for every physical X, tested on random ones); its distance
is d/√3; and it keeps the principal axes.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

import flexjoint
from arm_urdfs import CAD_MOMENTS, cad_inertia_arm, cad_tensor
from flexjoint.cli import main as cli_main
from flexjoint.errors import InvalidArgument, InvalidModel, ModelWarning
from flexjoint.inertias import nearest_physical_inertia, triangle_violation
from flexjoint.links import inertia_problem
from flexjoint.loading import load_links

SPRING = dict(stiffness=1000.0, motor_inertia=0.5, motor_damping=1.0)


def _random_physical(rng, count):
    """Random physical inertias: positive moments obeying the triangle inequality, random axes."""
    out = []
    while len(out) < count:
        w = rng.uniform(0.0, 0.05, 3)
        if w.sum() - 2 * w.max() < 0:
            continue
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        out.append(Q @ np.diag(w) @ Q.T)
    return out


# ---------------------------------------------------------------------------------------------
# the measure and the repair
# ---------------------------------------------------------------------------------------------


def test_triangle_violation_of_known_moments():
    assert triangle_violation(np.diag([1.0, 2.0, 3.3])) == pytest.approx(0.1, rel=1e-14)
    assert triangle_violation(np.diag([1.0, 2.0, 3.0])) == 0.0
    assert triangle_violation(np.diag([1.0, 2.0, 2.5])) == pytest.approx(-0.5 / 3, rel=1e-14)
    assert triangle_violation(np.diag([0.0, 0.0, 1.0])) == np.inf
    assert triangle_violation(cad_tensor(0.01)) == pytest.approx(0.01, rel=1e-9)  # rotated


@pytest.mark.parametrize("violation", [0.01, 0.25, 3.0])
def test_repair_is_the_nearest_physical_inertia(violation, rng):
    I = cad_tensor(violation)
    P = nearest_physical_inertia(I)
    w, V = np.linalg.eigh(I)
    d = w[2] - w[0] - w[1]
    # physical, on the boundary I1 + I2 = I3 (a flat body), the axes kept
    assert inertia_problem(P, rtol=1e-12) is None
    wp = np.linalg.eigvalsh(P)
    assert abs(wp[0] + wp[1] - wp[2]) < 1e-14 * wp.sum()
    np.testing.assert_allclose(V.T @ P @ V, np.diag(w + d / 3 * np.array([1, 1, -1])), rtol=0, atol=1e-15)
    assert np.linalg.norm(P - I) == pytest.approx(d / np.sqrt(3), rel=1e-9)
    # the projection onto the convex set of physical inertias: <I − P, X − P> ≤ 0 for all of it
    worst = max(float(np.sum((I - P) * (X - P))) for X in _random_physical(rng, 2000))
    assert worst <= 1e-15
    # and closer than the obvious alternatives: raising the two small moments, lowering the large
    raise_small = V @ np.diag(w + d / 2 * np.array([1, 1, 0])) @ V.T
    lower_large = V @ np.diag(w - d * np.array([0, 0, 1])) @ V.T
    assert np.linalg.norm(P - I) < min(np.linalg.norm(raise_small - I), np.linalg.norm(lower_large - I))


def test_repair_leaves_a_physical_inertia_alone():
    I = np.diag([1.0, 2.0, 2.5])
    np.testing.assert_array_equal(nearest_physical_inertia(I), I)


# ---------------------------------------------------------------------------------------------
# the three modes on a URDF that breaks the inequality by 1 %
# ---------------------------------------------------------------------------------------------


def _body_inertia_of(robot, joint):
    """The rotational inertia [kg·m²] of the body that ``joint`` moves, at its centre of mass."""
    model = robot.links.model
    return np.array(model.inertias[model.getJointId(joint)].inertia)


def test_warn_is_the_default_and_uses_the_inertia_as_given(tmp_path, rng):
    path = cad_inertia_arm(tmp_path, violation=0.01)
    with pytest.warns(ModelWarning) as record:
        robot = flexjoint.load(path, **SPRING)
    lines = [str(w.message) for w in record if issubclass(w.category, ModelWarning)]
    assert len(lines) == 1
    a, b = CAD_MOMENTS
    for word in ("link 'rod'", f"({a:.6g}, {b:.6g}, {1.01 * (a + b):.6g}) kg·m²", "by 1 %", "used as given",
                 "inertia='repair'", "inertia='strict'"):
        assert word in lines[0], (word, lines[0])
    (note,) = robot.links.inertia_notes
    assert note.link == "rod" and note.repaired is None and note.violation == pytest.approx(0.01, rel=1e-9)
    # the model is Pinocchio's own model of the file
    ref = pin.buildModelFromUrdf(str(path))
    q = rng.uniform(-1, 1, 2)
    M = pin.crba(ref, ref.createData(), q)
    np.testing.assert_allclose(robot.mass_matrix(q), np.triu(M) + np.triu(M, 1).T, rtol=1e-15)
    np.testing.assert_allclose(_body_inertia_of(robot, "j2"), cad_tensor(0.01), rtol=1e-12, atol=1e-18)


def test_strict_refuses_with_one_clear_message(tmp_path):
    path = cad_inertia_arm(tmp_path, violation=0.01)
    with pytest.raises(InvalidModel) as info:
        flexjoint.load(path, inertia="strict", **SPRING)
    msg = str(info.value)
    for word in ("cad_inertia_arm.urdf", "link 'rod' has a rotational inertia that breaks the triangle inequality",
                 "by 1 %", "inertia='warn'", "inertia='repair'"):
        assert word in msg, (word, msg)
    assert "that is breaks" not in msg


def test_repair_uses_the_nearest_physical_inertia(tmp_path, rng):
    path = cad_inertia_arm(tmp_path, violation=0.01)
    with pytest.warns(ModelWarning, match=r"link 'rod'.*by 1 %.*repaired to .* the nearest physical inertia"):
        robot = flexjoint.load(path, inertia="repair", **SPRING)
    I = cad_tensor(0.01)
    got = _body_inertia_of(robot, "j2")
    np.testing.assert_allclose(got, nearest_physical_inertia(I), rtol=0, atol=1e-15 * np.abs(I).max())
    assert inertia_problem(got, rtol=1e-9) is None
    (note,) = robot.links.inertia_notes
    np.testing.assert_allclose(note.repaired, np.linalg.eigvalsh(got), rtol=1e-12)
    # only that link changed: the other body and the masses are the file's
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        given = flexjoint.load(path, **SPRING)
    np.testing.assert_array_equal(_body_inertia_of(robot, "j1"), _body_inertia_of(given, "j1"))
    np.testing.assert_array_equal(robot.links.body_masses, given.links.body_masses)
    q = rng.uniform(-1, 1, 2)
    assert not np.allclose(robot.mass_matrix(q), given.mass_matrix(q), rtol=1e-9, atol=0)


@pytest.mark.parametrize("mode", ["warn", "repair", "strict"])
def test_not_positive_semi_definite_is_refused_in_every_mode(tmp_path, mode):
    path = cad_inertia_arm(tmp_path)
    text = path.read_text()
    start = text.index('<inertia ixx="', text.index('<link name="rod">'))
    end = text.index('"', start + len('<inertia ixx="'))
    path.write_text(text[:start] + '<inertia ixx="-0.01' + text[end:])
    with pytest.raises(InvalidModel, match=r"link 'rod' has a rotational inertia that is not positive semi-definite"):
        flexjoint.load(path, inertia=mode, **SPRING)


def test_links_welded_to_the_base_are_not_checked(tmp_path):
    """A link fixed to the base never moves: even a non-physical inertia there enters no dynamics."""
    path = cad_inertia_arm(tmp_path)
    path.write_text(path.read_text().replace(
        '<link name="base"/>',
        '<link name="base"/><link name="plate"><inertial><mass value="1"/>'
        '<inertia ixx="-1e-8" ixy="0" ixz="0" iyy="1e-8" iyz="0" izz="1e-7"/></inertial></link>'
        '<joint name="plate_mount" type="fixed"><parent link="base"/><child link="plate"/></joint>'))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelWarning)
        robot = flexjoint.load(path, **SPRING)
    assert [n.link for n in robot.links.inertia_notes] == ["rod"]
    assert sum("plate" in str(w.message) for w in caught) == 0


def test_inertia_mode_is_checked():
    with pytest.raises(InvalidArgument, match=r"inertia: must be one of 'warn', 'repair', 'strict'.*'fix'"):
        flexjoint.load("ur5", inertia="fix", **SPRING)
    with pytest.raises(InvalidArgument, match="inertia"):
        load_links("paper-printed", inertia=None)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------------------------


def test_cli_inertia_modes(tmp_path, capsys):
    path = str(cad_inertia_arm(tmp_path))
    spring = ["--stiffness", "1000", "--motor-inertia", "0.5", "--motor-damping", "1"]
    assert cli_main(["info", path, *spring]) == 0
    out, err = capsys.readouterr()
    assert "inertias:      link 'rod'" in out
    notes = err.strip().splitlines()
    assert len(notes) == 1 and notes[0].startswith("flexjoint info: note: robot 'cad_inertia_arm': link 'rod'")
    assert "--inertia repair" in notes[0] and "inertia='" not in notes[0]
    assert cli_main(["info", path, "--inertia", "repair", *spring]) == 0
    assert "repaired to" in capsys.readouterr().err
    assert cli_main(["info", path, "--inertia", "strict", *spring]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("flexjoint info: error: ") and "--inertia warn" in err[0]
    assert cli_main(["info", path, "--inertia", "lenient"]) == 1
    assert "--inertia" in capsys.readouterr().err
