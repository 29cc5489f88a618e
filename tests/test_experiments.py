"""The experiment engine: cases and their ids, plans, spec validation, the case function's metrics
against a direct computation, Parquet persistence and resume, the study renderers' boundary
logic, and ``flexjoint sweep`` end to end on short runs (the Dask executor: test_dask.py)."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from flexjoint import cli, controllers, paper
from flexjoint.errors import InvalidArgument, InvalidArgumentType, ResultFileError
from flexjoint.experiments import Case, LocalExecutor, Plan, ResultStore, collect, execute, run_case
from flexjoint.columns import metric_columns
from flexjoint.experiments import spec as sp
from flexjoint.experiments import studies

SHORT = dict(robot="paper-printed", duration=0.05)


# ---------------------------------------------------------------------------------------------
# paper.py


def test_scheme_factories_build_the_papers_laws():
    csmc = paper.scheme("proposed").controller(2)
    adrc = paper.scheme("ADRC").controller(2)
    assert isinstance(csmc, controllers.CSMC) and isinstance(adrc, controllers.ADRC)
    # default orders: GPIO m = 5 for the proposed scheme, the ESO (m = 1) for ADRC
    assert csmc.make_observer(2, 1e-4).m == 5 and adrc.make_observer(2, 1e-4).m == 1
    assert isinstance(paper.scheme("smc").controller(2), controllers.SMC)
    assert isinstance(paper.scheme("blsmc").controller(2), controllers.BLSMC)
    with pytest.raises(InvalidArgument, match="scheme"):
        paper.scheme("pid")


def test_table2_has_every_cell_once():
    assert {k[0] for k in paper.TABLE2} == set(paper.PAPER_SCHEMES)
    assert {k[1] for k in paper.TABLE2} == set(paper.WINDOWS)
    assert all(len(iae) == 2 and len(itae) == 2 for iae, itae in paper.TABLE2.values())


# ---------------------------------------------------------------------------------------------
# Case and Plan


def test_case_id_is_the_hash_of_canonical_json():
    c = Case(**SHORT, scheme="adrc")
    d = c.to_dict()
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    assert c.case_id == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert Case.from_dict(json.loads(c.to_json())) == c and hash(Case.from_dict(d)) == hash(c)
    # defaults resolve: the order ADRC uses by default is the same case as order=1 given
    assert Case(**SHORT, scheme="adrc", order=1).case_id == c.case_id
    assert Case(**SHORT, scheme="ADRC").case_id == c.case_id  # the paper's row name
    assert Case(**SHORT, scheme="adrc", omega_o=41.0).case_id != c.case_id


def test_case_id_is_the_same_in_another_process():
    c = Case(**SHORT, stiffness=(100.0, 120.0), lock=("a",), windows=((0.0, 0.05),))
    code = ("from flexjoint.experiments import Case; import json, sys; "
            "print(Case.from_dict(json.loads(sys.argv[1])).case_id)")
    env = {**os.environ, "PYTHONHASHSEED": "123"}
    out = subprocess.run([sys.executable, "-c", code, c.to_json()], capture_output=True, text=True, env=env,
                         check=True)
    assert out.stdout.strip() == c.case_id


@pytest.mark.parametrize("kw, key", [
    ({"scheme": "pid"}, "scheme"), ({"order": 0}, "order"), ({"omega_o": -1.0}, "omega_o"),
    ({"start": "moving"}, "start"), ({"duration": 0.00015}, "duration"), ({"log_every": 0}, "log_every"),
    ({"torque_limit": -1.0}, "torque_limit"), ({"variation": "wild"}, "variation"),
    ({"stiffness": (-1.0,)}, "stiffness"), ({"windows": ((2.0, 1.0),)}, "windows"),
])
def test_case_validation_names_the_field(kw, key):
    with pytest.raises(InvalidArgument) as exc:
        Case(**{**SHORT, **kw})
    assert exc.value.argument == key


def test_case_type_errors():
    with pytest.raises(InvalidArgumentType, match="omega_c"):
        Case(**SHORT, omega_c="fast")


def test_plan_drops_duplicates_and_resumes():
    a, b = Case(**SHORT), Case(**SHORT, scheme="adrc")
    p = Plan.of([a, b, Case(**SHORT)])
    assert len(p) == 2 and p.case_ids == (a.case_id, b.case_id)
    assert p.without({a.case_id}).cases == (b,)


# ---------------------------------------------------------------------------------------------
# the case function


@pytest.fixture(scope="module")
def short_runs():
    plan = Plan.of([Case(**SHORT), Case(**SHORT, scheme="adrc"),
                    Case(**SHORT, motor_inertia=(0.1,), variation="paper")])  # J − 0.2 < 0: the paper variation raises
    return plan, collect(plan, LocalExecutor(1), keep=True, progress=False)


def test_metrics_against_a_direct_sum(short_runs):
    plan, rs = short_runs
    case = plan.cases[0]
    res = rs.result(case)
    row = rs.row(case)
    dt = case.dt * case.log_every  # sample period of the logged errors
    inw = (res.t >= 0.0) & (res.t < 10.0)
    e = np.abs(res.ref[:, 0] - res.q)[inw]
    # rectangle rule: each sample's |e| holds for one logging period [t_k, t_k + Δ); ∫(t − t0) over
    # it is Δ (t_k − t0 + Δ/2). Sums of ~50 positive terms: agreement to a few ulp, rtol 1e-12.
    np.testing.assert_allclose([row["iae_0_10_q1"], row["iae_0_10_q2"]], e.sum(axis=0) * dt, rtol=1e-12)
    np.testing.assert_allclose([row["itae_0_10_q1"], row["itae_0_10_q2"]],
                               (e * (res.t[inw] - 0.0 + dt / 2)[:, None]).sum(axis=0) * dt, rtol=1e-12)
    assert np.isnan(row["iae_10_30_q1"])  # a window the run does not reach
    last = res.t >= res.t[-1] + dt - 1.0 - 1e-12
    np.testing.assert_allclose(row["max_abs_error_last_1s_q2"], np.abs(res.ref[last, 0, 1] - res.q[last, 1]).max())
    sat = np.mean(res.tau_cmd[inw] != res.tau[inw], axis=0)
    np.testing.assert_allclose([row["sat_0_10_q1"], row["sat_0_10_q2"]], sat)
    assert row["status"] == "ok" and row["error"] == "" and row["t_end"] == pytest.approx(case.duration)


def test_failing_case_is_an_error_row(short_runs):
    plan, rs = short_runs
    row = rs.row(plan.cases[2])
    assert row["status"] == "error" and "non-positive" in row["error"]
    assert np.isnan(row["iae_0_10_q1"])
    assert list(rs.table["case_id"]) == list(plan.case_ids)  # plan order, one row each


def test_run_case_is_pure():
    c = Case(**SHORT, scheme="adrc")
    a, b = run_case(c), run_case(c)
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert pd.Series(a).equals(pd.Series(b))  # NaN == NaN here: same keys, same values bit for bit


# ---------------------------------------------------------------------------------------------
# persistence


def test_store_parts_read_as_one_table_and_resume(tmp_path, short_runs):
    plan, _ = short_runs
    store = tmp_path / "results"
    first = Plan.of(plan.cases[:1])
    t1 = execute(first, LocalExecutor(1), store=store, progress=False)
    assert len(t1) == 1 and len(list(store.glob("part-*.parquet"))) == 1
    with pytest.raises(InvalidArgument, match="resume"):
        execute(plan, LocalExecutor(1), store=store, progress=False)
    # a crash leaves a hidden temporary file: readers ignore it
    (store / ".part-999999-dead.parquet.tmp").write_bytes(b"partial")
    seen = []
    t2 = execute(plan, LocalExecutor(1), store=store, resume=True, progress=False,
                 on_row=lambda c, r: seen.append(c.case_id))
    assert seen == list(plan.case_ids[1:])  # only the missing cases ran
    whole = pd.read_parquet(store)
    assert sorted(whole["case_id"]) == sorted(plan.case_ids) and len(whole) == len(plan)
    assert list(t2["case_id"]) == list(plan.case_ids)
    # every part has the explicit schema (no column typed by its first value)
    schemas = {str(pq.read_schema(p)) for p in store.glob("part-*.parquet")}
    assert len(schemas) == 1


def test_store_refuses_other_columns(tmp_path, short_runs):
    plan, _ = short_runs
    execute(Plan.of(plan.cases[:1]), LocalExecutor(1), store=tmp_path, progress=False)
    with pytest.raises(ResultFileError, match="other columns"):
        ResultStore(tmp_path, metric_columns(Case(**SHORT, windows=((0.0, 0.01),)).metric_windows, 2))


# ---------------------------------------------------------------------------------------------
# specs


def _spec(**kw):
    return {"robot": "paper-printed", "scheme": "csmc", "duration": 0.05, **kw}


@pytest.mark.parametrize("spec, key", [
    (_spec(colour="red"), "colour"),
    (_spec(grid={"omega_x": [1]}), "grid.omega_x"),
    (_spec(grid={"omega_o": []}), "grid.omega_o"),
    (_spec(grid={"omega_o": 40}), "grid.omega_o"),
    (_spec(grid={"order": [1.5]}), "grid.order"),
    (_spec(duration="long"), "duration"),
    (_spec(scheme=["csmc", "pid"]), "scheme"),
    (_spec(random={"n": 0, "stiffness_scale": [0.8, 1.2]}), "random.n"),
    (_spec(random={"n": 3, "stiffness_scale": [1.2, 0.8]}), "random.stiffness_scale"),
    (_spec(random={"n": 3}), "random"),
    (_spec(grid={"mass_scale": [1.0]}, random={"n": 2, "mass_scale": [0.9, 1.1]}), "random.mass_scale"),
    (_spec(study={"nme": "x"}), "study.nme"),
    (_spec(grid={"omega_o": [-40.0]}), "grid.omega_o"),
    (_spec(random={"n": 2, "omega_o": [-1.0, 1.0]}), "random.omega_o"),
    (_spec(omega_o=40.0, grid={"omega_o": [50.0]}), "grid.omega_o"),
    (_spec(duration=0.00015), "duration"),
    (_spec(seed=-3), "seed"),
    (_spec(log_every=10000, duration=0.2), "log_every"),
    (_spec(windows=[[1]]), "windows"),
    (_spec(windows="0:1"), "windows"),
    (_spec(lock="joint1"), "lock"),
    (_spec(study={"name": "nonsense"}), "study.name"),
    (_spec(grid={"input_gain_scale": [0.0]}), "grid.input_gain_scale"),
    (_spec(grid={"scenario": ["nominal"]}, variation="paper"), "variation"),
    (_spec(plant="bullet"), "plant"),
])
def test_spec_errors_name_the_key(spec, key):
    with pytest.raises((InvalidArgument, InvalidArgumentType)) as exc:
        sp.parse_spec(spec)
    assert exc.value.argument == key


def test_spec_grid_and_random_plan():
    spec = sp.parse_spec(_spec(scheme=["csmc", "adrc"], grid={"omega_o": [40, 80], "input_gain_scale": [0.5, 2.0]},
                               random={"n": 3, "seed": 7, "stiffness_scale": [0.8, 1.2]}))
    plan = sp.plan_from_spec(spec)
    assert len(plan) == 2 * 2 * 2 * 3
    # the same draws for every scheme and grid point (common random numbers), inside the range
    ks = sorted({c.stiffness_scale for c in plan})
    assert len(ks) == 3 and all(0.8 <= k <= 1.2 for k in ks)
    cells = {(c.scheme, c.omega_o, c.motor_inertia_scale) for c in plan}
    assert len(cells) == 2 * 2 * 2
    for cell in cells:
        draws = sorted(c.stiffness_scale for c in plan
                       if (c.scheme, c.omega_o, c.motor_inertia_scale) == cell)
        assert draws == ks, cell
    rng = np.random.default_rng(7)
    np.testing.assert_array_equal(sorted(rng.uniform(0.8, 1.2, 3)), ks)
    assert {round(c.motor_inertia_scale, 12) for c in plan} == {2.0, 0.5}  # r = α/α0 → J scale 1/r
    assert sp.plan_from_spec(spec).case_ids == plan.case_ids  # deterministic


def test_shipped_studies_parse():
    for name in studies.STUDIES:
        spec, _ = sp.load_spec(studies.study_path(name))
        assert len(sp.plan_from_spec(spec)) > 0 and spec["study"]["name"] == name


def test_robustness_boundary_midpoints():
    r = np.round(np.arange(0.5, 2.01, 0.1), 10)
    ok = (r > 0.75) & (r < 1.35)
    lo, hi = studies.robustness_boundary(r, ok)
    assert lo == pytest.approx(0.75) and hi == pytest.approx(1.35)
    assert studies.robustness_boundary(r, np.ones_like(ok)) == (-np.inf, np.inf)


def test_study_names_are_checked():
    for name in studies.STUDIES:
        studies.check_study({"study": {"name": name}})
    studies.check_study({})  # no [study]: the generic summary
    with pytest.raises(InvalidArgument, match="montecarlo") as exc:
        studies.check_study({"study": {"name": "nonsense"}})
    assert exc.value.argument == "study.name"


# ---------------------------------------------------------------------------------------------
# flexjoint sweep


def test_sweep_end_to_end(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('robot = "paper-printed"\nscheme = ["csmc", "adrc"]\nduration = 0.05\n'
                    '[grid]\nomega_o = [40, 60]\n')
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert {"results", "summary.csv", "summary.md", "spec.toml", "iae.png"} <= set(os.listdir(out))
    assert (out / "spec.toml").read_text() == spec.read_text()
    table = pd.read_parquet(out / "results")
    summary = pd.read_csv(out / "summary.csv")
    assert len(table) == len(summary) == 4 and set(table["status"]) == {"ok"}
    # nothing left to do: --resume runs no case and rewrites the same summary
    assert cli.main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet", "--resume"]) == 0
    assert len(pd.read_parquet(out / "results")) == 4
    # a changed spec cannot resume into the same folder
    spec.write_text(spec.read_text().replace("60", "80"))
    assert cli.main(["sweep", str(spec), "--out", str(out), "--quiet", "--resume"]) == 1


def test_sweep_bad_spec_exits_1(tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text('robot = "paper-printed"\n[grid]\nomega_o = []\n')
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 1
    assert "grid.omega_o" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # validated before anything was written


def _synthetic_robustness():
    """A robustness table whose runs are stable exactly inside the linear margin."""
    from flexjoint.design import input_gain_margin

    recs = []
    rs = np.round(np.arange(0.5, 2.0001, 0.05), 10)
    for m in (1, 3, 5):
        lo, hi = input_gain_margin(m, 40.0, 9.0)
        for r in rs:
            ok = lo < r < hi
            recs.append({"order": m, "motor_inertia_scale": 1.0 / r, "omega_o": 40.0, "omega_c": 9.0,
                         "scheme": "csmc", "status": "ok" if ok else "diverged at t = 1 s",
                         "max_abs_error_last_1s_q1": 1e-3 if ok else np.nan,
                         "max_abs_error_last_1s_q2": 1e-3 if ok else np.nan, "iae_0_10_q1": 0.1})
    return pd.DataFrame(recs)


def test_robustness_renderer_agrees_with_a_margin_shaped_table():
    text, figs = studies.render_robustness(_synthetic_robustness(), {"stable_error": 0.1})
    rows = [line for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) == 3 and all(line.rstrip(" |").endswith("yes") for line in rows), text
    assert "robustness.png" in figs


def test_montecarlo_quantiles():
    rng = np.random.default_rng(3)
    t = pd.DataFrame({"scheme": ["csmc"] * 50 + ["adrc"] * 50, "status": ["ok"] * 99 + ["error"],
                      "iae_0_10_q1": rng.lognormal(size=100), "iae_0_10_q2": rng.lognormal(size=100)})
    s = studies.montecarlo_summary(t, (0.25, 0.5))
    row = s[(s.scheme == "adrc") & (s.joint == "q2")].iloc[0]
    assert row["runs"] == 49 and row["failed"] == 1
    assert row["q50"] == np.quantile(t["iae_0_10_q2"][50:99], 0.5)


@pytest.mark.slow
def test_robustness_upper_boundary_matches_the_linear_margin():
    """The shipped robustness study's setting, near the upper edge only (m = 3…5, r = 1.15…1.35):
    the simulated stability boundary on the printed plant lies within the grid step (0.05) of
    the chain model's margin. (The lower edge does not: the printed plant stays stable ~0.1 below
    the chain model's lower bound, e.g. m = 5 at r = 0.80, 0.85 — see the study's summary.)"""
    from flexjoint.design import input_gain_margin

    spec, _ = sp.load_spec(studies.study_path("robustness"))
    rs = [1.15, 1.2, 1.25, 1.3, 1.35]
    spec = sp.parse_spec({**{k: v for k, v in spec.items() if k not in ("grid", "study")},
                          "scheme": spec["scheme"][0], "grid": {"order": [3, 4, 5], "input_gain_scale": rs}})
    t = execute(sp.plan_from_spec(spec), LocalExecutor(2), progress=False)
    ok = studies.stable(t, 0.1)
    for m in (3, 4, 5):
        sel = (t["order"] == m).to_numpy()
        r = 1.0 / t["motor_inertia_scale"].to_numpy()[sel]
        flags = ok[sel][np.argsort(r)]
        stable_r = np.sort(r)[flags]
        assert flags[0] and not flags[-1]  # the edge is inside the tested range
        edge = 0.5 * (stable_r.max() + np.sort(r)[~flags].min())
        assert abs(edge - input_gain_margin(m, 40.0, 9.0)[1]) <= 0.05, (m, edge)


#: The README's robustness table (grid step 0.05): per GPIO order, r values on each side of
#: the simulated edges it reports — the last stable and the first unstable grid value (None:
#: the grid's end, r = 0.5, is still stable).
README_EDGES = {1: ((None, 0.5), (1.45, 1.5)), 2: ((0.5, 0.55), (1.35, 1.4)), 5: ((0.75, 0.8), (1.2, 1.25))}


@pytest.mark.slow
def test_robustness_lower_edges_and_the_low_orders_match_the_readme():
    """The shipped study's setting at the grid points around the edges the README reports for
    m = 1, 2 (both edges) and m = 5 (the lower edge, which sits ≈ 0.1 below the chain model's
    margin; the upper one is the test above): stable on the inner side, unstable on the outer,
    so each reported edge is the midpoint it names (m = 1 still stable at r = 0.5: "< 0.5")."""
    from flexjoint.design import input_gain_margin

    spec, _ = sp.load_spec(studies.study_path("robustness"))
    base = {k: v for k, v in spec.items() if k not in ("grid", "study")}
    cases = []
    for m, ((lo_out, lo_in), (hi_in, hi_out)) in README_EDGES.items():
        for r in (lo_out, lo_in, hi_in, hi_out):
            if r is not None:
                cases += sp.plan_from_spec(sp.parse_spec({**base, "scheme": spec["scheme"][0], "order": m,
                                                          "input_gain_scale": r})).cases
    t = execute(Plan.of(cases), LocalExecutor(2), progress=False)
    ok = studies.stable(t, spec["study"]["stable_error"])
    got = {(int(m), round(1.0 / s, 10)): bool(f) for m, s, f in zip(t["order"], t["motor_inertia_scale"], ok)}
    for m, ((lo_out, lo_in), (hi_in, hi_out)) in README_EDGES.items():
        assert got[(m, lo_in)] and got[(m, hi_in)], m
        assert not got[(m, hi_out)], m
        assert lo_out is None or not got[(m, lo_out)], m
    # m = 5: the simulated lower edge (0.775) is ≈ 0.1 below the chain model's (0.869)
    assert 0.05 < input_gain_margin(5, 40.0, 9.0)[0] - 0.775 < 0.15


# ---------------------------------------------------------------------------------------------
# the Monte-Carlo and tuning renderers on real tables


def _markdown_rows(text: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines()
            if line.startswith("| ") and not line.startswith("| scheme")]


def test_montecarlo_renderer_on_a_real_sweep():
    """The shipped study's spec, shortened (3 draws, 0.1 s, two windows): the rendered quantile
    table is np.quantile of the table's own IAE columns (printed to 4 digits), one box plot per
    window and joint with one box per scheme holding that scheme's runs."""
    spec, _ = sp.load_spec(studies.study_path("montecarlo"))
    spec = sp.parse_spec({**spec, "duration": 0.1, "windows": [[0.0, 0.05], [0.05, 0.1]],
                          "random": {**spec["random"], "n": 3}})
    plan = sp.plan_from_spec(spec)
    table = execute(plan, LocalExecutor(1))
    assert len(table) == 6 and set(table["status"]) == {"ok"}
    text, figs, summary = studies.render(table, spec["study"])
    rows = _markdown_rows(text.split("## Monte-Carlo")[1])
    qs = spec["study"]["quantiles"]
    assert len(rows) == 2 * 2 * 2  # schemes × windows × joints
    for scheme, window, joint, runs, failed, *cells in rows:
        col = f"iae_{window.replace('–', '_')}_{joint}"
        v = table[table["scheme"] == scheme][col].to_numpy(float)
        assert int(runs) == 3 and int(failed) == 0
        assert [float(c) for c in cells] == [float(f"{np.quantile(v, p):.4g}") for p in qs]
    fig = figs["montecarlo_iae.png"]
    axes = fig.get_axes()
    assert len(axes) == 4 and {ax.get_title() for ax in axes} == {
        f"IAE q{j}, {w} s" for j in (1, 2) for w in ("0–0.05", "0.05–0.1")}
    assert all(len(ax.get_xticklabels()) == 2 for ax in axes)  # csmc, adrc
    assert set(summary["scheme"]) == {"csmc", "adrc"}


@pytest.mark.slow  # 8 runs and a design() of the arm: ≈ 13 s warm
def test_tuning_renderer_on_a_real_sweep():
    """A 2 × 2 ω_o × ω_c grid on the physical two-link, nominal and arm scenario, 0.2 s: each
    heat map holds log10 of the table's worst-joint max |e| (last 1 s) at its grid cell, the
    design's choice is marked where design() puts it, and the text names each map's minimum."""
    import flexjoint
    from flexjoint.design import design

    spec, _ = sp.load_spec(studies.study_path("tuning"))
    base = {k: v for k, v in spec.items() if k not in ("robot", "stiffness", "motor_inertia", "motor_damping")}
    spec = sp.parse_spec({**base, "robot": "two-link", "duration": 0.2,
                          "grid": {**spec["grid"], "omega_o": [100.0, 300.0], "omega_c": [5.0, 10.0]}})
    table = execute(sp.plan_from_spec(spec), LocalExecutor(1))
    assert len(table) == 8 and set(table["status"]) == {"ok"}
    text, figs, _ = studies.render(table, spec["study"])
    d = design(flexjoint.load("two-link"))
    fig = figs["tuning.png"]
    maps = [ax for ax in fig.get_axes() if ax.images]
    assert [ax.get_title().split(" ")[0] for ax in maps] == ["nominal", "arm"]
    cols = [c for c in table.columns if c.startswith("max_abs_error_last_1s_q")]
    for ax in maps:
        scen = ax.get_title().split(" ")[0]
        sub = table[table["scenario"] == scen]
        img = np.asarray(ax.images[0].get_array())
        for _, r in sub.iterrows():
            i, j = [5.0, 10.0].index(r["omega_c"]), [100.0, 300.0].index(r["omega_o"])
            assert img[i, j] == np.log10(np.nanmax(r[cols].to_numpy(float)))
        (x,), (y,) = ax.lines[0].get_xdata(), ax.lines[0].get_ydata()
        assert x == np.interp(d.omega_o, [100.0, 300.0], [0, 1]) and y == np.interp(d.omega_c, [5.0, 10.0], [0, 1])
        best = sub.loc[sub[cols].max(axis=1).idxmin()]
        assert (f"- {scen}: smallest max |e| {best[cols].max():.3g} rad at ω_o = {best['omega_o']:g}, "
                f"ω_c = {best['omega_c']:g}.") in text
    assert f"- design(): ω_o = {d.omega_o:g}, ω_c = {d.omega_c:g}" in text
