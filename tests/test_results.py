"""Tests of scenarios.StudyResult save / load: schema, atomicity, corrupt files."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from _fake_results import fake_adaptation, fake_reaching
from _processes import stop

import scenarios
from scenarios import StudyResult, TrialRecord, _results


@pytest.fixture(scope="module")
def fake():
    return fake_adaptation()


def test_schema_and_round_trip(tmp_path, fake):
    written = fake.save(tmp_path, figures=False)
    assert set(written) == {"results", "trajectories", "study"}
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["format"] == "ilqg-ld/results" and doc["version"] == 1
    assert doc["kind"] == "adaptation"
    assert {"config", "records", "reference", "trajectories", "summary"} <= set(doc)
    assert doc["config"]["package_version"] == "0.1.0"
    assert len(doc["records"]) == fake.config["n_baseline"] + fake.config["n_field"] + fake.config["n_washout"]
    for rec in doc["records"]:  # the per-trial keys
        for key in ("trial", "phase", "mpd_m", "deviation_m", "oracle_gap_m", "endpoint_error_m",
                    "cost", "oracle_cost", "iterations", "solve_time_s", "num_rfs",
                    "model_error", "coactivation"):
            assert key in rec
    assert isinstance(doc["records"][0]["n_updates"], int)  # numpy scalars converted
    assert doc["trajectories"]["shapes"]["hand"] == list(fake.trajectories["hand"].shape)
    loaded = StudyResult.load(tmp_path)
    assert type(loaded) is StudyResult
    assert loaded.kind == "adaptation" and [r.to_dict() for r in loaded.records] == doc["records"]
    assert loaded.records == fake.records and loaded.study == fake.study
    assert loaded.references == fake.references
    assert loaded.summary() == fake.summary() == doc["summary"]
    for key, arr in fake.trajectories.items():
        np.testing.assert_array_equal(loaded.trajectories[key], arr)
    # the study written beside the results re-creates the run's study
    study = scenarios.load_study(tmp_path / "study.toml")
    assert study.to_dict() == {k: fake.config[k] for k in study.to_dict()}


def test_nonfinite_values_become_null_with_warning(tmp_path, fake, caplog):
    recs = list(fake.records)
    recs[0] = dataclasses.replace(recs[0], model_error=float("nan"))
    bad = dataclasses.replace(fake, records=recs)
    with caplog.at_level("WARNING"):
        bad.save(tmp_path, figures=False)
    assert "records[0].model_error" in caplog.text
    doc = json.loads((tmp_path / "results.json").read_text())  # strict JSON, no NaN token
    assert doc["records"][0]["model_error"] is None
    assert np.isnan(StudyResult.load(tmp_path).records[0].model_error)  # read back as NaN


def test_rejects_unstorable_data_before_touching_files(tmp_path, fake):
    fake.save(tmp_path, figures=False)
    before = (tmp_path / "results.json").read_bytes()
    bad = dataclasses.replace(fake, config={**fake.config, "oops": object()})
    with pytest.raises(TypeError, match=r"config\.oops"):
        bad.save(tmp_path, figures=False)
    bad = dataclasses.replace(fake, trajectories={**fake.trajectories,
                                                  "oops": np.array([object()])})
    with pytest.raises(TypeError, match="oops"):
        bad.save(tmp_path, figures=False)
    assert (tmp_path / "results.json").read_bytes() == before
    with pytest.raises(TypeError, match=r"records\[0\] must be a TrialRecord"):
        dataclasses.replace(fake, records=[{"cost": 1.0}])
    with pytest.raises(TypeError, match="TrialRecord.cost must be a real number"):
        TrialRecord(cost="1.0")
    with pytest.raises(ValueError, match="kind must be one of"):
        dataclasses.replace(fake, kind="other")


def test_interrupt_mid_write_leaves_no_corrupt_results(tmp_path, fake, monkeypatch):
    fake.save(tmp_path, figures=False)  # an earlier, complete run
    real_write = _results.os.fdopen

    class Interrupting:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            self.fh.write(data[: len(data) // 2])  # half the bytes, then Ctrl-C
            raise KeyboardInterrupt

    def fdopen(fd, mode):
        return Interrupting(real_write(fd, mode))

    monkeypatch.setattr(_results.os, "fdopen", fdopen)
    with pytest.raises(KeyboardInterrupt):
        fake.save(tmp_path, figures=False)
    monkeypatch.undo()
    # the old results.json was removed first, no half-written file is in place, no temp left
    assert not (tmp_path / "results.json").exists()
    assert not list(tmp_path.glob(".*.tmp"))
    with pytest.raises(FileNotFoundError, match="did the run finish"):
        StudyResult.load(tmp_path)
    npz = np.load(tmp_path / "trajectories.npz")  # the previous complete file is intact
    assert "hand" in npz.files


def test_interrupt_in_results_json_write(tmp_path, fake, monkeypatch):
    real = _results.atomic_write_text

    def failing(path, text):
        if str(path).endswith("results.json"):
            raise KeyboardInterrupt
        return real(path, text)

    monkeypatch.setattr(_results, "atomic_write_text", failing)
    with pytest.raises(KeyboardInterrupt):
        fake.save(tmp_path, figures=False)
    assert not (tmp_path / "results.json").exists()


@pytest.mark.parametrize("content, match", [
    (b"{not json", "corrupt JSON"),
    (b"\xff\xfe\x00", "corrupt JSON"),
    (b'{"format": "someone-else", "version": 1}', "not an ilqg-ld results file"),
    (b"[1, 2]", "not an ilqg-ld results file"),
    (b'{"format": "ilqg-ld/results", "version": 99}', "newer ilqg-ld"),
    (b'{"format": "ilqg-ld/results", "version": "1"}', "invalid results version"),
    (b'{"format": "ilqg-ld/results", "version": 1, "kind": "adaptation", "config": {}}',
     "'records' must be a list"),
    (b'{"format": "ilqg-ld/results", "version": 1, "kind": "adaptation", "config": {}, '
     b'"records": [{"cost": 1.0, "oops": 2}], "reference": {}}', r"records\[0\]: unknown record key"),
    (b'{"format": "ilqg-ld/results", "version": 1, "kind": "adaptation", "config": {}, '
     b'"records": [{"cost": "high"}], "reference": {}}', r"records\[0\]: TrialRecord.cost"),
    (b'{"format": "ilqg-ld/results", "version": 1, "kind": "other", "config": {}, '
     b'"records": [], "reference": {}}', "kind 'other'"),
])
def test_load_rejects_corrupt_and_foreign_files(tmp_path, content, match):
    (tmp_path / "results.json").write_bytes(content)
    with pytest.raises(ValueError, match=match):
        StudyResult.load(tmp_path / "results.json")


def test_load_detects_mismatched_trajectories(tmp_path, fake):
    fake.save(tmp_path, figures=False)
    other = tmp_path / "other"
    fake_reaching().save(other, figures=False)
    (tmp_path / "trajectories.npz").write_bytes((other / "trajectories.npz").read_bytes())
    with pytest.raises(ValueError, match="SHA-256 differs"):
        StudyResult.load(tmp_path)
    loaded = StudyResult.load(tmp_path, trajectories=False)  # records still readable
    assert loaded.trajectories == {}
    (tmp_path / "trajectories.npz").unlink()
    with pytest.raises(FileNotFoundError, match="trajectories file"):
        StudyResult.load(tmp_path)


def _edit(doc, path, value):
    """Set (value not None) or delete (None) the nested key ``path`` of ``doc``."""
    *parents, last = path
    for key in parents:
        doc = doc[key]
    if value is None:
        del doc[last]
    else:
        doc[last] = value


@pytest.mark.parametrize("path, value, match", [
    (("kind",), "banana", "kind 'banana' is not one of"),
    (("kind",), "reaching", "a reaching result needs trajectories 'analytic_hand'"),
    (("records", 0), 5, r"records\[0\]: a record must be a table, got int"),
    (("records", 0), ["trial", 1], r"records\[0\]: a record must be a table, got list"),
    (("records", 0, "phase"), "banana", r"records\[0\]: TrialRecord.phase must be one of"),
    (("records", 0, "planner"), "oracle", r"records\[0\]: TrialRecord.planner must be one of"),
    (("records", 0, "trial"), 0, r"records\[0\]: TrialRecord.trial must be >= 1"),
    (("reference", "null", "phase"), "lunch", r"reference.null: TrialRecord.phase"),
    (("trajectories", "shapes", "hand"), [1, 2, 3], "stored shape of 'hand' is \\[1, 2, 3\\]"),
    (("trajectories", "shapes", "extra"), [3], "name different arrays \\(extra\\)"),
    (("trajectories", "shapes"), None, "holds no 'shapes' table"),
    (("records", -1), None, r"trajectories\['X'\] has shape \(9, 21, 4\), expected one row "
                            r"per record \(8\)"),
])
def test_load_validates_every_field(tmp_path, fake, path, value, match):
    fake.save(tmp_path, figures=False)
    doc = json.loads((tmp_path / "results.json").read_text())
    StudyResult.load(tmp_path)  # the unedited file loads
    _edit(doc, path, value)
    (tmp_path / "results.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=match):
        StudyResult.load(tmp_path)


def test_out_dir_must_be_a_folder(tmp_path, fake):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValueError, match="is not a folder"):
        fake.save(f, figures=False)


def test_reaching_kind(tmp_path):
    fake_reaching().save(tmp_path, figures=False)
    loaded = StudyResult.load(tmp_path)
    assert loaded.kind == "reaching" and loaded.study.kind == "reaching"
    assert loaded.references["analytic"] == fake_reaching().references["analytic"]
    assert isinstance(loaded.references["analytic"], tuple)


def test_stale_figures_of_an_earlier_run_are_removed(tmp_path, fake):
    (tmp_path / "reaching.png").write_bytes(b"old")
    (tmp_path / "hand_paths.png").write_bytes(b"old")
    (tmp_path / "notes.txt").write_text("mine")
    fake.save(tmp_path, figures=False)
    assert not (tmp_path / "reaching.png").exists() and not (tmp_path / "hand_paths.png").exists()
    assert (tmp_path / "notes.txt").read_text() == "mine"  # other files are left alone


def test_records_table_one_row_per_record(fake):
    table = fake.records_table()
    n = len(fake.records)
    assert all(v.ndim == 1 and v.shape == (n,) for v in table.values())
    np.testing.assert_array_equal(table["trial"], [r.trial for r in fake.records])
    assert table["trial"].dtype == np.int64 and table["phase"][0] == "baseline"
    np.testing.assert_array_equal(table["num_rfs_1"], [r.num_rfs[1] for r in fake.records])
    assert "planner" not in table and "cost_ratio" not in table  # never set: no column
    reach = fake_reaching().records_table()
    assert list(reach["planner"][:2]) == ["analytic", "learned"]


def test_trial_record_fields_are_documented():
    # the docs' results schema is generated from these fields and the Attributes section
    import re

    doc = TrialRecord.__doc__.split("Attributes\n    ----------\n")[1]
    entries = dict(re.findall(r"^    (\w+) : (.+)$", doc, flags=re.M))
    assert list(entries) == [f.name for f in dataclasses.fields(TrialRecord)]
    for f in dataclasses.fields(TrialRecord):  # optional fields say so
        assert f.type.endswith("| None") == entries[f.name].endswith("or None"), f.name


def test_loads_version_1_files_of_the_previous_release(tmp_path):
    # a version-1 file as the previous release wrote it (records as plain tables,
    # extra keys per kind) reads back into TrialRecords
    rec = {"trial": 1, "phase": "baseline", "mpd_m": 0.1, "deviation_m": 0.0,
           "oracle_gap_m": 0.0, "endpoint_error_m": 1e-4, "joint_error_rad": 1e-4,
           "final_speed": 0.01, "perp_error_at_peak_speed_m": 0.05, "cost": 0.18,
           "oracle_cost": 0.18, "coactivation": 1e-4, "bound_share": 0.5, "u_range": [0.0, 0.9],
           "iterations": 3, "solve_time_s": 0.01, "status": "tol_fun", "planned_cost": 0.18,
           "stationarity": 0.01, "num_rfs": [5, 5], "model_error": None, "n_updates": 100,
           "coverage": 1.0, "model_oracle_cost": 0.19, "target_index": 0}
    ref = {k: v for k, v in rec.items() if k not in ("trial", "phase", "num_rfs", "model_error",
                                                       "n_updates", "coverage",
                                                       "model_oracle_cost", "target_index")}
    doc = {"format": "ilqg-ld/results", "version": 1, "kind": "adaptation",
           "config": scenarios.Study().to_dict(), "records": [rec],
           "reference": {"null": ref, "oracle": {"field": ref}}, "summary": "old"}
    (tmp_path / "results.json").write_text(json.dumps(doc))
    loaded = StudyResult.load(tmp_path, trajectories=False)
    r = loaded.records[0]
    assert r.trial == 1 and r.num_rfs == (5, 5) and np.isnan(r.model_error) and r.planner is None
    assert loaded.references["null"].trial is None and loaded.references["oracle"]["field"].cost == 0.18
    assert loaded.study == scenarios.Study()


def test_summary_shows_first_worst_last_and_block_means():
    # a washout blow-up in its third trial, hidden by a first/last-only summary
    base = fake_adaptation(n_baseline=2, n_field=7, n_washout=4)
    recs = list(base.records)
    wash = [i for i, r in enumerate(recs) if r.phase == "washout"]
    recs[wash[2]] = dataclasses.replace(recs[wash[2]], oracle_gap_m=0.140, endpoint_error_m=0.09)
    res = dataclasses.replace(base, records=tuple(recs))
    lines = res.summary().splitlines()
    washout = [ln for ln in lines if ln.strip().startswith("washout")][0]
    w = [recs[i] for i in wash]
    assert (f"gap first {1e3 * w[0].oracle_gap_m:.1f} / worst 140.0 (trial {w[2].trial}) / last "
            f"{1e3 * w[-1].oracle_gap_m:.1f} mm") in washout
    assert f"end first {1e3 * w[0].endpoint_error_m:.1f} / worst 90.0 (trial {w[2].trial})" in washout
    field = [r for r in recs if r.phase == "field"]
    blocks = [np.mean([r.oracle_gap_m for r in field[:5]]), np.mean([r.oracle_gap_m for r in field[5:]])]
    block_line = lines[lines.index([ln for ln in lines if ln.strip().startswith("field")][0]) + 1]
    assert f"gap means per 5 trials: {1e3 * blocks[0]:.1f}, {1e3 * blocks[1]:.1f} mm" in block_line


def test_fits_are_stored_in_results_json(tmp_path):
    fake = fake_adaptation(n_baseline=3, n_field=8, n_washout=5)
    fake.save(tmp_path, figures=False)
    doc = json.loads((tmp_path / "results.json").read_text())
    fits = fake.learning_fits()
    assert doc["fits"] == fits and fits["measure"] == "oracle_gap_m"
    assert fits["field"]["accepted"] and fits["field"]["tau_trials"] == pytest.approx(1.5, rel=1e-6)
    assert fits["washout"]["tau_trials"] == pytest.approx(1.2, rel=1e-6)
    assert StudyResult.load(tmp_path).learning_fits() == fits


# --------------------------------------------------------------------------- the folder lock
#: a save that stops inside the folder's lock, before its first file, until ``go`` exists
_HELD_SAVE = r"""
import sys, time
from pathlib import Path
from _fake_results import fake_adaptation
from scenarios import _results
out, go = Path(sys.argv[1]), Path(sys.argv[2])
real = _results.atomic_write_bytes
def held(path, data):
    print("writing", flush=True)
    while not go.exists():
        time.sleep(0.02)
    return real(path, data)
_results.atomic_write_bytes = held
fake_adaptation(seed=1).save(out, figures=False)
"""


def test_two_saves_into_one_folder_the_second_fails_the_first_loads(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    from ilqg_ld.io import LOCK_NAME, FolderLocked

    here = Path(__file__).resolve().parent
    paths = [str(here.parent), str(here)] + [p for p in os.environ.get("PYTHONPATH", "")
                                             .split(os.pathsep) if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
    out, go = tmp_path / "out", tmp_path / "go"
    first = subprocess.Popen([sys.executable, "-c", _HELD_SAVE, str(out), str(go)], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert first.stdout.readline() == "writing\n", first.stderr.read()
        before = sorted(p.name for p in out.iterdir())
        assert before == [LOCK_NAME]
        with pytest.raises(FolderLocked) as info:  # a RuntimeError
            fake_adaptation(seed=2).save(out, figures=False)
        msg = str(info.value)
        assert os.fspath(out) in msg and f"pid {first.pid}" in msg and LOCK_NAME in msg
        assert sorted(p.name for p in out.iterdir()) == before  # the second wrote nothing
        go.touch()
        assert first.wait(timeout=60) == 0, first.stderr.read()
    finally:
        stop(first)
    assert not (out / LOCK_NAME).exists()
    loaded = StudyResult.load(out)
    assert loaded.records == fake_adaptation(seed=1).records
    assert loaded.records != fake_adaptation(seed=2).records
    # the folder is free again: the second save now succeeds
    fake_adaptation(seed=2).save(out, figures=False)
    assert StudyResult.load(out).records == fake_adaptation(seed=2).records


def test_save_takes_over_the_stale_lock_of_a_dead_process(tmp_path, caplog):
    import os
    import socket
    import subprocess
    import sys

    from ilqg_ld.io import LOCK_NAME

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / LOCK_NAME).write_text(json.dumps(
        {"pid": dead.pid, "host": socket.gethostname(), "started": 0.0}))
    fake_adaptation().save(tmp_path, figures=False)
    assert "removing the stale lock" in caplog.text and f"pid {dead.pid} is gone" in caplog.text
    assert not (tmp_path / LOCK_NAME).exists()
    assert StudyResult.load(tmp_path).records == fake_adaptation().records
    # a live holder (here: this process's parent, as if another run): refused, untouched
    lock = {"pid": os.getppid(), "host": socket.gethostname(), "started": 0.0}
    (tmp_path / LOCK_NAME).write_text(json.dumps(lock))
    before = (tmp_path / "results.json").read_bytes()
    with pytest.raises(RuntimeError, match=f"pid {os.getppid()}"):
        fake_adaptation(seed=3).save(tmp_path, figures=False)
    assert (tmp_path / "results.json").read_bytes() == before
    assert json.loads((tmp_path / LOCK_NAME).read_text()) == lock
