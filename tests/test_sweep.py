"""Sweeps: the sweep file, a real 4-worker Dask LocalCluster (TCP on loopback) with a killed
client and a resumed run, a failing point, the tidy table and claims against direct
computations from the point folders, and bitwise determinism alone vs on the cluster."""
from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _processes import stop

import scenarios
from scenarios import Study, Sweep, TrialRecord, claim_figures, cli, load_sweep

ROOT = Path(__file__).resolve().parents[1]

# Tiny points: 500 babbling samples, no exploratory reaches, 1 + 2 + 1 trials of 0.2 s.
TINY = """\
study = "default_adaptation"
mode = "zip"

[set]
n_baseline = 1
n_field = 2
n_washout = 1
horizon_s = 0.2
learner.kind = "lwpr"
learner.n_babble = 500
"loop.explore_trials" = 0

[axes]
"""
# 8 good points (two fields x 4 seeds) and a 9th whose plant cannot be built (substeps 0)
CLUSTER_AXES = """\
seed = [0, 1, 2, 3, 0, 1, 2, 3, 4]
field = ["constant:2", "constant:2", "constant:2", "constant:2",
         "constant:-2", "constant:-2", "constant:-2", "constant:-2", "constant:2"]
"plant_options.substeps" = [1, 1, 1, 1, 1, 1, 1, 1, 0]
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _cli(argv, capsys):
    try:
        status = cli.main(argv)
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, err


# --------------------------------------------------------------------------- the sweep file
def test_product_and_zip_points(tmp_path):
    base = TINY.replace('mode = "zip"', 'mode = "product"')
    sw = load_sweep(_write(tmp_path / "p.toml", base + 'seed = "0-2"\n'
                           'field = ["constant:1", "curl:0.25"]\n'))
    assert sw.axis_names == ("seed", "field")
    assert [dict(p.axes) for p in sw.points] == [
        {"seed": s, "field": f} for s in (0, 1, 2) for f in ("constant:1", "curl:0.25")]
    p = sw.points[3]
    assert p.study.seed == 1 and p.study.field.kind == "curl" and p.study.field.magnitude == 0.25
    # [set] applies to every point, nested and quoted dotted keys alike
    assert all(q.study.learner.kind == "lwpr" and q.study.learner.n_babble == 500
               and q.study.loop.explore_trials == 0 and q.study.n_field == 2 for q in sw.points)
    # a point is a full study: the same as the study built directly
    direct = Study.from_dict({"n_baseline": 1, "n_field": 2, "n_washout": 1, "horizon_s": 0.2,
                              "learner": {"kind": "lwpr", "n_babble": 500},
                              "loop": {"explore_trials": 0}, "seed": 1, "field": "curl:0.25"})
    assert p.study.replace(name=direct.name) == direct
    assert len({q.id for q in sw.points}) == 6
    zipped = load_sweep(_write(tmp_path / "z.toml", TINY + 'seed = [4, 5]\n'
                               '"weights.w_e" = [0.5, 2.0]\n'))
    assert [(q.study.seed, q.study.weights.w_e) for q in zipped.points] == [(4, 0.5), (5, 2.0)]


def test_point_ids_follow_the_study_not_the_position(tmp_path):
    a = load_sweep(_write(tmp_path / "a.toml", TINY + "seed = [1, 2]\n"))
    b = load_sweep(_write(tmp_path / "b.toml", TINY + "seed = [0, 1, 2]\n"))
    assert [p.id for p in a.points] == [p.id for p in b.points[1:]]
    assert all(len(p.id) == 12 and int(p.id, 16) >= 0 for p in b.points)


def test_a_plant_axis_takes_that_plants_defaults(tmp_path):
    sw = load_sweep(_write(tmp_path / "s.toml", TINY + 'plant = ["kawato", "todorov-li"]\n'))
    tl = Study.default("adaptation", "todorov-li")
    assert sw.points[1].study.weights == tl.weights


@pytest.mark.parametrize("body, message", [
    ("seed = [0]\n[extra]\n", "unknown key 'extra' in the sweep"),
    ('seed = "3-1"\n', "axes.seed: range '3-1' is empty"),
    ('seed = "0..4"\n', "axes.seed: expected a list of values or a range"),
    ("seed = 3\n", "axes.seed: expected a list of values or a range"),
    ("seed = []\n", "axes.seed: needs at least one value"),
    ("seed = [0, 1]\nfield = [\"none\"]\n", "mode = 'zip' needs axes of one length, got seed: 2"),
    ("n_field = [1, 2]\n", "n_field is both in [set] and in [axes]"),
    ("seed = [1, 1]\n", "points 0 and 1 (seed=1) are the same study"),
    ('"learner.n_babbl" = [1]\n', "unknown key 'learner.n_babbl'"),
    ("seed = [0, -1]\n", "seed must be >= 0, got -1 (point 1: seed=-1)"),
])
def test_bad_sweeps_name_the_key(tmp_path, body, message):
    with pytest.raises((TypeError, ValueError)) as info:
        load_sweep(_write(tmp_path / "bad.toml", TINY + body))
    assert message in str(info.value)
    assert str(info.value).startswith(str(tmp_path / "bad.toml"))


def test_study_key_is_required_and_resolved(tmp_path):
    with pytest.raises(ValueError, match="missing key 'study'"):
        Sweep.from_dict({"axes": {"seed": [0]}})
    with pytest.raises(ValueError, match="study 'no_such_study' not found .*default_adaptation"):
        Sweep.from_dict({"study": "no_such_study"})
    _write(tmp_path / "mine.toml", 'plant = "todorov-li"\nn_field = 3\n')
    sw = Sweep.from_dict({"study": "mine.toml", "axes": {"seed": "0-1"}}, base_dir=tmp_path)
    assert [(p.study.plant, p.study.n_field) for p in sw.points] == [("todorov-li", 3)] * 2


def test_cli_errors_exit_2_naming_the_key(tmp_path, capsys):
    bad = _write(tmp_path / "bad.toml", TINY + '"weights.w_q" = [1.0]\n')
    status, _, err = _cli(["sweep", str(bad), "--out", str(tmp_path / "o")], capsys)
    assert status == 2 and "weights.w_q" in err
    status, _, err = _cli(["sweep", str(tmp_path / "none.toml")], capsys)
    assert status == 2 and "not found" in err
    status, _, err = _cli(["sweep", str(bad), "--workers", "2", "--scheduler", "tcp://x:1"],
                          capsys)
    assert status == 2 and "not allowed with" in err
    status, _, err = _cli(["sweep-report", str(tmp_path)], capsys)
    assert status == 2 and "sweep.json" in err


# --------------------------------------------------------------------------- the folder lock
#: a sweep (workers=0) whose points wait for ``go``, then write a made-up result each
_HELD_SWEEP = r"""
import sys, time
from pathlib import Path
from _fake_results import fake_adaptation
import scenarios
from scenarios import _sweep_run
sweep_file, out, go = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
def point(folder, study_dict, *, figures=False):
    print("running", flush=True)
    while not go.exists():
        time.sleep(0.02)
    fake_adaptation().save(folder, figures=False)
    return {"status": "done", "wall_s": 0.0, "study_s": 0.0}
_sweep_run.run_point = point
report = scenarios.run_sweep(scenarios.load_sweep(sweep_file), out, workers=0, progress=False,
                             say=lambda text: None)
assert len(report["done"]) == 2, report
"""


def _no_points(calls):
    def point(folder, study_dict, *, figures=False):
        calls.append(Path(folder).name)
        raise AssertionError("no point should run")
    return point


def test_a_sweep_started_twice_into_one_folder_fails_clearly_and_resumes(tmp_path, capsys,
                                                                         monkeypatch):
    from ilqg_ld.io import LOCK_NAME, FolderLocked
    from scenarios import _sweep_run

    sweep_file = _write(tmp_path / "two.toml", TINY + "seed = [0, 1]\n")
    sweep = load_sweep(sweep_file)
    out, go = tmp_path / "out", tmp_path / "go"
    env = _env()
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "tests"), env["PYTHONPATH"]])
    first = subprocess.Popen([sys.executable, "-c", _HELD_SWEEP, str(sweep_file), str(out),
                              str(go)], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    calls = []
    monkeypatch.setattr(_sweep_run, "run_point", _no_points(calls))
    try:
        assert first.stdout.readline() == "running\n", first.stderr.read()
        manifest = (out / "sweep.json").read_bytes()
        with pytest.raises(FolderLocked) as info:  # a RuntimeError
            scenarios.run_sweep(sweep, out, workers=0, progress=False, say=lambda text: None)
        msg = str(info.value)
        assert os.fspath(out) in msg and f"pid {first.pid}" in msg and LOCK_NAME in msg
        status, _, err = _cli(["sweep", str(sweep_file), "--out", str(out), "--workers", "0",
                               "--quiet"], capsys)
        assert status == 2 and f"pid {first.pid}" in err and "Traceback" not in err
        status, _, err = _cli(["sweep-report", str(out), "--no-figures"], capsys)
        assert status == 2 and f"pid {first.pid}" in err
        assert (out / "sweep.json").read_bytes() == manifest and not calls
        assert not (out / "sweep.parquet").exists()
        go.touch()
        assert first.wait(timeout=120) == 0, first.stderr.read()
    finally:
        stop(first)
    assert not (out / LOCK_NAME).exists()
    assert not list((out / "points").glob(f"*/{LOCK_NAME}"))
    # the same sweep again resumes: both points are done, none runs, the report is written
    report = scenarios.run_sweep(sweep, out, workers=0, progress=False, say=lambda text: None)
    assert sorted(report["skipped"]) == sorted(p.id for p in sweep.points) and not calls
    scenarios.write_sweep_report(out, figures=False)
    assert (out / "sweep.parquet").exists() and not (out / LOCK_NAME).exists()


def test_a_killed_sweeps_lock_is_taken_over_and_a_locked_point_is_not_written(
        tmp_path, monkeypatch, caplog):
    import socket

    from ilqg_ld.io import LOCK_NAME
    from scenarios import _sweep_run

    sweep = load_sweep(_write(tmp_path / "one.toml", TINY + "seed = [0]\n"))
    out = tmp_path / "out"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    holder = {"pid": dead.pid, "host": socket.gethostname(), "started": 0.0}
    out.mkdir()
    (out / LOCK_NAME).write_text(json.dumps(holder))
    ran = []

    def point(folder, study_dict, *, figures=False):
        ran.append(Path(folder).name)
        assert (out / LOCK_NAME).exists()  # the sweep holds its folder while points run
        return {"status": "failed", "error": "made up", "wall_s": 0.0}
    monkeypatch.setattr(_sweep_run, "run_point", point)
    report = scenarios.run_sweep(sweep, out, workers=0, progress=False, say=lambda text: None)
    assert ran == [sweep.points[0].id] and report["failed"] == ran
    assert f"pid {dead.pid} is gone" in caplog.text and not (out / LOCK_NAME).exists()
    # a point folder another live process holds: reported failed, nothing written into it
    monkeypatch.undo()
    folder = out / "points" / sweep.points[0].id
    live = {**holder, "pid": os.getppid()}
    (folder / LOCK_NAME).write_text(json.dumps(live))
    before = sorted(p.name for p in folder.iterdir())
    res = _sweep_run.run_point(folder, sweep.points[0].study.to_dict())
    assert res["status"] == "failed" and f"pid {os.getppid()}" in res["error"]
    assert sorted(p.name for p in folder.iterdir()) == before


# --------------------------------------------------------------------------- on a LocalCluster
def _env():
    paths = [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
    env.pop("NUMBA_NUM_THREADS", None)
    return env


def _sweep_cmd(sweep_file, out, workers):
    return [sys.executable, "-m", "scenarios.cli", "sweep", str(sweep_file), "--out", str(out),
            "--workers", str(workers), "--quiet"]


def _done(out: Path) -> set[str]:
    return {p.parent.name for p in (out / "points").glob("*/results.json")}


def _log_events(out: Path, pid: str) -> list[str]:
    path = out / "points" / pid / "run.log"
    return [line.split()[1] for line in path.read_text().splitlines()] if path.exists() else []


@pytest.fixture(scope="module")
def cluster_sweep(tmp_path_factory):
    """The 9-point sweep on a 4-worker LocalCluster: the client is killed once 3 points are
    done, then the same sweep resumes on a scheduler with 2 workers. Returns (sweep, out, done_before_kill,
    second run's CompletedProcess)."""
    import psutil

    tmp = tmp_path_factory.mktemp("sweep")
    sweep_file = _write(tmp / "tiny.toml", TINY + CLUSTER_AXES)
    sweep = load_sweep(sweep_file)
    out = tmp / "out"
    # one point here first: a fresh checkout compiles numba's kernels once, into the cache
    # that the workers then load, instead of in four workers at once
    warm = load_sweep(_write(tmp / "warm.toml", TINY + "seed = [0]\n"))
    assert scenarios.run_sweep(warm, tmp / "warm", workers=0, progress=False,
                               say=lambda text: None)["done"]
    proc = subprocess.Popen(_sweep_cmd(sweep_file, out, 4), env=_env(), cwd=tmp,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    try:
        while len(_done(out)) < 3:
            assert proc.poll() is None, f"the sweep ended early: {proc.stderr.read().decode()}"
            assert time.monotonic() < deadline, "3 points did not finish in 300 s"
            time.sleep(0.1)
        children = psutil.Process(proc.pid).children(recursive=True)
    finally:
        proc.send_signal(signal.SIGKILL)  # the client dies; its workers follow it
        proc.wait()
        proc.stderr.close()
    _, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, "worker processes outlived their killed client"
    done_before = _done(out)
    assert 3 <= len(done_before) < 9
    # resumed on "another" cluster: 2 workers of a scheduler started here, reached over TCP
    from distributed import LocalCluster

    from scenarios._sweep_run import _pinned_environment

    with _pinned_environment():
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=":0", host="127.0.0.1")
    try:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        cmd = _sweep_cmd(sweep_file, out, 0)[:-3] + ["--scheduler", cluster.scheduler_address,
                                                     "--quiet"]
        second = subprocess.run(cmd, env=_env(), cwd=tmp, capture_output=True, text=True,
                                timeout=240)
    finally:
        cluster.close()
    return sweep, out, done_before, second


def test_resume_runs_every_point_once(cluster_sweep):
    sweep, out, done_before, second = cluster_sweep
    assert second.returncode == 1, second.stderr  # the failing point
    good = [p.id for p in sweep.points[:8]]
    assert _done(out) == set(good)
    for pid in good:
        events = _log_events(out, pid)
        assert events.count("done") == 1, (pid, events)
        if pid in done_before:  # finished before the kill: skipped by the re-run
            assert events == ["start", "done"], (pid, events)


def test_failing_point_is_recorded_and_the_others_run(cluster_sweep):
    sweep, out, _, second = cluster_sweep
    bad = sweep.points[8].id
    doc = json.loads((out / "points" / bad / "error.json").read_text())
    assert doc["format"] == "ilqg-ld/sweep-error"
    assert "substeps" in doc["error"] and "Traceback" in doc["traceback"]
    assert not (out / "points" / bad / "results.json").exists()
    assert f"1 point(s) failed ({bad})" in second.stderr
    claims = json.loads((out / "claims.json").read_text())
    assert claims["failed"] == [bad] and claims["not_run"] == []


def test_table_has_every_point_trial_and_record_measure(cluster_sweep):
    import pandas as pd

    sweep, out, _, _ = cluster_sweep
    df = pd.read_parquet(out / "sweep.parquet")
    assert len(df) == 8 * 4 and df["point"].nunique() == 8
    csv = pd.read_csv(out / "sweep.csv")
    assert list(csv.columns) == list(df.columns) and len(csv) == len(df)
    assert list(df.columns[:7]) == ["point", "study", "kind", "plant", "seed", "field",
                                    "plant_options.substeps"]
    p = sweep.points[5]
    rows = df[df["point"] == p.id].sort_values("trial")
    assert set(rows["seed"]) == {1} and set(rows["field"]) == {"constant:-2"}
    res = scenarios.StudyResult.load(out / "points" / p.id, trajectories=False)
    # every measure of every record, against the records read directly
    for f in dataclasses.fields(TrialRecord):
        values = [getattr(r, f.name) for r in res.records]
        if all(v is None for v in values):
            assert f.name not in df.columns
            continue
        if isinstance(values[0], tuple):
            for j in range(len(values[0])):
                assert list(rows[f"{f.name}_{j}"]) == [v[j] for v in values], f.name
        else:
            assert list(rows[f.name]) == values, f.name
    import pyarrow.parquet as pq

    meta = json.loads(pq.read_schema(out / "sweep.parquet").metadata[b"ilqg-ld"])
    assert meta == {"format": "ilqg-ld/sweep-table", "version": 1}


def test_claims_per_condition_match_the_points(cluster_sweep):
    sweep, out, _, _ = cluster_sweep
    claims = json.loads((out / "claims.json").read_text())
    assert claims["condition_axes"] == ["field", "plant_options.substeps"]
    assert claims["criteria"] == scenarios.CLAIM_CRITERIA
    conds = {c["axes"]["field"]: c for c in claims["conditions"]}
    assert set(conds) == {"constant:2", "constant:-2"}
    for field, cond in conds.items():
        pts = [p for p in sweep.points[:8] if p.axes["field"] == field]
        figs = [claim_figures(scenarios.StudyResult.load(out / "points" / p.id)) for p in pts]
        assert cond["n_points"] == 4 and sorted(cond["points"]) == sorted(p.id for p in pts)
        for name, stats in cond["figures"].items():
            v = np.array([f[name] for f in figs])
            q25, med, q75 = np.percentile(v, [25, 50, 75])
            assert stats["median"] == pytest.approx(med, rel=1e-12, abs=1e-15)
            assert stats["iqr"] == pytest.approx(q75 - q25, rel=1e-12, abs=1e-15)
        for crit, k in cond["passes"].items():
            assert k == sum(f["holds"][crit] for f in figs)
        assert cond["all_pass"] == sum(all(f["holds"].values()) for f in figs)


def test_report_figures_and_redraw(cluster_sweep, tmp_path, capsys):
    _, out, _, _ = cluster_sweep
    for name in ("sweep_learning_curves", "sweep_claims_vs_field", "sweep_pass_counts"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = (out / "claims.json").read_text()
    status, stdout, err = _cli(["sweep-report", str(out), "--format", "svg"], capsys)
    assert status == 0, err
    assert (out / "claims.json").read_text() == before
    assert (out / "sweep_pass_counts.svg").read_text().lstrip().startswith("<?xml")


def test_points_alone_equal_the_clusters_bitwise(cluster_sweep, tmp_path):
    """The 8 points run again in this process, one after another, without Dask: identical
    to those of the LocalCluster (done before the kill) and of the scheduler (after)."""
    sweep, out, done_before, _ = cluster_sweep
    good = load_sweep(_write(tmp_path / "good.toml", TINY + CLUSTER_AXES.replace(
        ", 4]", "]").replace(', "constant:2"]', "]").replace(", 0]", "]")))
    assert [p.id for p in good.points] == [p.id for p in sweep.points[:8]]
    assert 0 < len(done_before) < 8  # both clusters ran some of them
    report = scenarios.run_sweep(good, tmp_path / "alone", workers=0, progress=False,
                                 say=lambda text: None)
    assert report["done"] == [p.id for p in good.points]
    for p in good.points:
        a = scenarios.StudyResult.load(tmp_path / "alone" / "points" / p.id)
        b = scenarios.StudyResult.load(out / "points" / p.id)
        for ra, rb in zip(a.records, b.records, strict=True):
            da, db = ra.to_dict(), rb.to_dict()
            da.pop("solve_time_s"), db.pop("solve_time_s")  # a wall time
            assert json.dumps(da, sort_keys=True) == json.dumps(db, sort_keys=True)
        assert set(a.trajectories) == set(b.trajectories)
        for key in a.trajectories:
            assert np.array_equal(a.trajectories[key], b.trajectories[key]), key


# --------------------------------------------------------------------------- the claims sweep
def test_claims_sweep_file_is_the_claims_grid():
    """The shipped claims_sweep.toml: every seed in every claims field for both learners,
    each point the default study with those three keys changed."""
    shipped = load_sweep(ROOT / "scenarios" / "studies" / "claims_sweep.toml")
    fields = ["constant:1.5", "constant:-1.5", "constant:3", "constant:-3", "curl:0.25",
              "curl:-0.25"]
    assert shipped.axis_names == ("learner.kind", "field", "seed")
    assert len(shipped.points) == 2 * 6 * 10
    for p in shipped.points[::7]:
        want = Study.default().replace(seed=p.axes["seed"], field=p.axes["field"],
                                       learner={"kind": p.axes["learner.kind"]})
        assert p.study.replace(name="x") == want.replace(name="x")
    assert [p.axes["field"] for p in shipped.points[:20:10]] == fields[:2]


def test_claims_benchmark_points_are_a_sweep():
    import importlib.util

    spec = importlib.util.spec_from_file_location("adaptation_claims",
                                                  ROOT / "benchmarks" / "adaptation_claims.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    import argparse

    args = argparse.Namespace(study=None, plant=None, set=["learner.n_babble=100"],
                              learner="lwpr", no_motor_noise=False, seeds=["0-1", "5"],
                              fields=["constant:2", "curl:0.25"])
    sw = bench.claims_sweep(args)
    assert [(str(p.study.field), p.study.seed) for p in sw.points] == [
        (str(scenarios.FieldSpec.parse(f)), s) for f in ("constant:2", "curl:0.25")
        for s in (0, 1, 5)]
    want = Study.default().replace(learner={"kind": "lwpr", "n_babble": 100})
    assert sw.points[0].study.replace(name="x") == want.replace(name="x")


def test_shipped_sweeps_are_not_listed_as_studies():
    from scenarios._sweep import shipped_studies, shipped_sweeps

    assert [p.stem for p in shipped_sweeps()] == ["claims_sweep"]
    assert "claims_sweep" not in [p.stem for p in cli._shipped_studies()]
    assert "claims_sweep" not in [p.stem for p in shipped_studies()]


def test_sweep_from_python_data():
    base = {"n_baseline": 1, "n_field": 2, "n_washout": 1}
    sw = Sweep(base=base, settings={"learner.n_babble": 100},
               axes={"seed": [3, 4], "weights.w_e": (0.5,)})
    assert [(p.study.seed, p.study.weights.w_e, p.study.learner.n_babble) for p in sw.points] == \
        [(3, 0.5, 100), (4, 0.5, 100)]
    with pytest.raises(TypeError, match="axes.seed\\[0\\]"):
        Sweep(base=base, settings={}, axes={"seed": [object()]})
    with pytest.raises(ValueError, match="mode must be one of"):
        Sweep(base=base, settings={}, axes={}, mode="grid")
