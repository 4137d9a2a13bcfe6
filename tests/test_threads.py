"""Thread discipline (ilqg_ld._threads): the budget, the limits, results independent of the
BLAS and numba thread counts, thread settings and versions in results.json."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ilqg_ld
from ilqg_ld import _threads

ROOT = Path(__file__).resolve().parents[1]


def test_budget_from_the_environment(monkeypatch):
    monkeypatch.delenv("ILQG_LD_THREADS", raising=False)
    assert ilqg_ld.thread_budget() == 1
    monkeypatch.setenv("ILQG_LD_THREADS", " 3 ")
    assert ilqg_ld.thread_budget() == 3
    for bad in ("0", "two", "-1", "1.5"):
        monkeypatch.setenv("ILQG_LD_THREADS", bad)
        with pytest.raises(ValueError, match="ILQG_LD_THREADS must be a whole number >= 1"):
            ilqg_ld.thread_budget()


def test_limit_threads_sets_and_restores_blas_and_numba(monkeypatch):
    import numba
    from threadpoolctl import threadpool_info, threadpool_limits

    monkeypatch.delenv("ILQG_LD_THREADS", raising=False)

    def blas():
        return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})

    n_max = numba.config.NUMBA_NUM_THREADS
    with threadpool_limits(2, user_api="blas"):
        before_blas, before_numba = blas(), numba.get_num_threads()
        with ilqg_ld.limit_threads():
            assert blas() == [1] and numba.get_num_threads() == 1
            with ilqg_ld.limit_threads(1):  # nested, same count: unchanged
                assert blas() == [1]
            with ilqg_ld.limit_threads(2):
                assert blas() == [2] and numba.get_num_threads() == min(2, n_max)
                monkeypatch.setenv("ILQG_LD_THREADS", "1")
                with ilqg_ld.limit_threads():  # inherits the enclosing block's count
                    assert blas() == [2]
                monkeypatch.delenv("ILQG_LD_THREADS")
            assert blas() == [1] and numba.get_num_threads() == 1
        assert blas() == before_blas and numba.get_num_threads() == before_numba
    with pytest.raises(ValueError, match="n must be >= 1"):
        with ilqg_ld.limit_threads(0):
            pass
    assert _threads._active == []


def test_thread_settings_are_json_and_name_the_budget(monkeypatch):
    monkeypatch.setenv("ILQG_LD_THREADS", "2")
    s = ilqg_ld.thread_settings()
    json.dumps(s)
    assert s["budget"] == 2 and s["environment"]["ILQG_LD_THREADS"] == "2"
    assert s["blas"] and all(b["num_threads"] >= 1 for b in s["blas"])


def test_uncached_kernels_names_a_size_never_compiled(tmp_path, monkeypatch):
    from ilqg_ld import uncached_kernels

    monkeypatch.setenv("ILQG_LD_CACHE_DIR", str(tmp_path))  # an empty cache folder
    assert uncached_kernels(4, 6) == ["backward_4x6"]
    assert uncached_kernels(40, 6) == []  # above the specialisation limits: the generic kernel
    (tmp_path / "__pycache__").mkdir()
    (tmp_path / "__pycache__" / "backward_4x6_0123._backward_kernel-9.py311.nbi").write_bytes(b"")
    assert uncached_kernels(4, 6) == []


# ------------------------------------------------------------------ whole studies in subprocesses
SHORT = ["adapt", "--babble", "1500", "--dt", "0.02", "--horizon", "0.2", "--baseline", "1",
         "--field-trials", "2", "--washout", "1", "--set", "loop.explore_trials=2",
         "--no-figures", "--quiet"]
TIMING_KEYS = {"solve_time_s", "wall_time_s", "babble_time_s", "learn_time_s", "time_s",
               "threads", "command"}


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _run_short(out: Path, blas: int, numba: int) -> tuple[dict, dict]:
    paths = [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths), OPENBLAS_NUM_THREADS=str(blas),
               OMP_NUM_THREADS=str(blas), MKL_NUM_THREADS=str(blas),
               NUMBA_NUM_THREADS=str(numba))
    env.pop("ILQG_LD_THREADS", None)
    proc = subprocess.run([sys.executable, "-m", "scenarios.cli", *SHORT, "--out", str(out)],
                          env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "results.json").read_text())
    with np.load(out / "trajectories.npz") as z:
        arrays = {k: z[k] for k in z.files}
    return doc, arrays


def test_results_are_bitwise_the_same_for_any_blas_and_numba_thread_count(tmp_path):
    # (before the package limited its threads, the GP fit's weights, and through the loop every
    # record, differed between OPENBLAS_NUM_THREADS=1 and 2)
    one, one_arrays = _run_short(tmp_path / "one", 1, 1)
    two, two_arrays = _run_short(tmp_path / "two", 2, 2)
    assert _strip(one["records"]) == _strip(two["records"])
    assert _strip(one["reference"]) == _strip(two["reference"])
    assert _strip(one["config"]) == _strip(two["config"])
    assert one_arrays.keys() == two_arrays.keys()
    for key, a in one_arrays.items():
        np.testing.assert_array_equal(a, two_arrays[key], err_msg=key)
    # results.json records the versions and the thread settings of each run
    assert one["config"]["versions"]["numpy"] == np.__version__
    assert set(one["config"]["versions"]) >= {"ilqg-ld", "numpy", "scipy", "numba", "casadi",
                                              "mujoco", "threadpoolctl", "python"}
    assert one["config"]["threads"]["budget"] == 1
    assert one["config"]["threads"]["environment"]["OPENBLAS_NUM_THREADS"] == "1"
    assert two["config"]["threads"]["environment"]["NUMBA_NUM_THREADS"] == "2"
    assert two["config"]["threads"]["numba_max"] == 2
