"""flexjoint.animation and ``flexjoint animate``: the drawn arm against closed-form kinematics,
the GIF's frames against the run, and the command's checks."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from flexjoint import cli
from flexjoint.animation import ArmDrawing, animate
from flexjoint.errors import InvalidArgument
from flexjoint.experiments import Case, run_case
from flexjoint.loading import load_links
from flexjoint.simulate import SimulationResult


@pytest.fixture(scope="module")
def run():
    """0.3 s of the physical two-link's default case (CSMC, the paper's scenario)."""
    _, res = run_case(Case(duration=0.3), keep=True, errors="raise")
    return res


def test_drawing_is_the_closed_form_kinematics():
    """Pinocchio's forward kinematics of the Table 1 URDF (joints about y, the arm in the x–z
    plane) draws the same elbow and tip as the closed-form trigonometry of l1, l2 (x–y plane):
    independent computations that agree to rounding (|x| ≤ 2 m, a few ulps)."""
    urdf, closed = ArmDrawing(load_links(None)), ArmDrawing(load_links("two-link-closed-form"))
    rng = np.random.default_rng(7)
    for q in rng.uniform(-np.pi, np.pi, size=(20, 2)):
        a, b = urdf.segments(q), closed.segments(q)
        assert a.shape == b.shape == (2, 2, 3)
        np.testing.assert_allclose(a[..., [0, 2]], b[..., [0, 1]], rtol=0, atol=1e-15)
        assert np.all(a[..., 1] == 0) and np.all(b[..., 2] == 0)


def test_gif_frames_follow_the_run(run, tmp_path):
    path, frames = animate(run, tmp_path / "run.gif", fps=20, max_frames=50)
    # 0.3 s at 20 frames/s: the end points and every 50 ms between them
    assert frames == round(float(run.t[-1] - run.t[0]) * 20) + 1
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == frames
        im.seek(0)
        first = np.asarray(im.convert("RGB"), dtype=int)
        im.seek(frames - 1)
        last = np.asarray(im.convert("RGB"), dtype=int)
    assert np.abs(first - last).sum() > 0  # the arm and the deflection bars moved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.gif"]  # no temporary left


def test_max_frames_caps_a_long_run(run, tmp_path):
    assert run.animate(tmp_path / "a.gif", fps=1000, max_frames=7)[1] == 7


@pytest.mark.parametrize("kw, arg", [({"fps": 0}, "fps"), ({"max_frames": 1}, "max_frames"),
                                     ({"robot": load_links("ur5")}, "robot")])
def test_bad_arguments_name_themselves(run, tmp_path, kw, arg):
    with pytest.raises(InvalidArgument, match=f"^{arg}"):
        animate(run, tmp_path / "x.gif", **kw)
    assert list(tmp_path.iterdir()) == []


def test_cli_animate(run, tmp_path, capsys):
    run.to_npz(tmp_path / "result.npz")
    assert SimulationResult.from_npz(tmp_path / "result.npz").meta["settings"]["source"] == "two-link"
    assert cli.main(["animate", str(tmp_path / "result.npz"), "--out", str(tmp_path / "m.gif"),
                     "--max-frames", "4", "--no-progress"]) == 0
    assert "m.gif: 4 frames of 'two-link'" in capsys.readouterr().out
    with Image.open(tmp_path / "m.gif") as im:
        assert im.n_frames == 4


@pytest.mark.parametrize("extra, names", [
    (["--out", "m.png"], "--out"),
    (["--out", "m.gif", "--robot", "ur5"], "--robot"),
    (["--out", "m.gif", "--max-frames", "1"], "--max-frames"),
])
def test_cli_animate_refuses_in_one_line(run, tmp_path, capsys, monkeypatch, extra, names):
    run.to_npz(tmp_path / "result.npz")
    monkeypatch.chdir(tmp_path)
    assert cli.main(["animate", "result.npz", *extra]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and names in err[0] and "Traceback" not in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.npz"]


def test_cli_animate_missing_result(tmp_path, capsys):
    assert cli.main(["animate", str(tmp_path / "none.npz"), "--out", str(tmp_path / "m.gif")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "none.npz" in err[0]
