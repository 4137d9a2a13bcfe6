"""ilqg_ld.io: atomic saves keep the previous file on every failure, files get the umask."""
from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from ilqg_ld import io


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


@pytest.mark.skipif(os.name != "posix", reason="POSIX file modes")
@pytest.mark.parametrize("mask", [0o022, 0o007, 0o077])
def test_written_files_get_the_users_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        io.atomic_write_text(tmp_path / "a.txt", "x")
        io.write_npz(tmp_path / "m.npz", {"format": "f", "version": 1}, {"a": np.zeros(3)})
        with open(tmp_path / "ref.txt", "w") as fh:  # what open() gives
            fh.write("x")
    finally:
        os.umask(old)
    expected = 0o666 & ~mask
    assert (tmp_path / "ref.txt").stat().st_mode & 0o777 == expected
    for name in ("a.txt", "m.npz"):
        assert (tmp_path / name).stat().st_mode & 0o777 == expected, name


class Boom(Exception):
    pass


def _raise(exc):
    def write(fh):
        fh.write(b"partial")
        raise exc
    return write


@pytest.mark.parametrize("exc", [Boom("disk full"), KeyboardInterrupt(), OSError(28, "No space")])
def test_a_failing_write_keeps_the_previous_file_and_no_tmp(tmp_path, exc):
    dest = tmp_path / "f.bin"
    io.atomic_write_bytes(dest, b"previous")
    with pytest.raises(type(exc)):
        io.atomic_write(dest, _raise(exc))
    assert dest.read_bytes() == b"previous" and _leftovers(tmp_path) == []


def test_a_failing_replace_leaves_no_tmp(tmp_path):
    (tmp_path / "d").mkdir()  # os.replace of a file onto a folder fails
    with pytest.raises(OSError):
        io.atomic_write_bytes(tmp_path / "d", b"x")
    assert _leftovers(tmp_path) == [] and (tmp_path / "d").is_dir()


def test_write_npz_refuses_a_nonfinite_header_before_writing(tmp_path):
    dest = tmp_path / "m.npz"
    with pytest.raises(ValueError):
        io.write_npz(dest, {"format": "f", "version": 1, "x": float("nan")}, {})
    assert list(tmp_path.iterdir()) == []


def _write_forever(dest):
    v = 1
    while True:
        io.write_npz(dest, {"format": "kill-test", "version": 1, "n": v},
                     {"a": np.full(200_000, float(v))})
        v += 1


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_save_killed_at_random_points_leaves_the_previous_file_loadable(tmp_path):
    # 20 forked writers, each SIGKILLed at a seeded random moment while it rewrites the file
    # in a loop: the file is always a complete version (header and array agree), never partial
    dest = tmp_path / "m.npz"
    io.write_npz(dest, {"format": "kill-test", "version": 1, "n": 0}, {"a": np.zeros(200_000)})
    delays = np.random.default_rng(15).uniform(0.0, 0.1, 20)
    seen = set()
    for delay in delays:
        pid = os.fork()
        if pid == 0:  # the child writes until it is killed
            try:
                _write_forever(dest)
            finally:
                os._exit(1)
        time.sleep(delay)
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
        header, arrays = io.read_npz(dest, "kill-test")
        io.check_format(dest, header, "kill-test", 1, "kill-test", "kill-test")
        assert arrays["a"].shape == (200_000,)
        assert np.all(arrays["a"] == header["n"])
        seen.add(header["n"])
    assert len(seen) > 1  # the kills did land at different points of the writing
    # a killed writer may leave its temporary file; the next save still works beside it
    io.write_npz(dest, {"format": "kill-test", "version": 1, "n": -1}, {"a": np.ones(3)})
    assert io.read_npz(dest, "kill-test")[0]["n"] == -1


# --------------------------------------------------------------------------- FolderLock
def _dead_pid() -> int:
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_folder_lock_is_reentrant_in_its_thread_and_removed_by_the_outermost(tmp_path):
    path = tmp_path / io.LOCK_NAME
    outer = io.FolderLock(tmp_path).acquire()
    held = path.read_bytes()
    with io.FolderLock(tmp_path):  # e.g. StudyResult.save inside the CLI's lock
        with io.FolderLock(tmp_path / "." / ""):  # the same folder, spelled otherwise
            assert path.read_bytes() == held  # re-entering leaves the holder's file alone
        assert path.exists()
    assert path.exists()  # the outer holder still holds it
    outer.release()
    assert not path.exists()
    outer.release()  # idempotent
    # one object acquired twice is released twice
    lock = io.FolderLock(tmp_path)
    lock.acquire(), lock.acquire()
    lock.release()
    assert path.exists()
    lock.release()
    assert not path.exists()


def test_another_thread_of_the_process_is_refused(tmp_path):
    import threading

    errors = []

    def other():
        try:
            io.FolderLock(tmp_path).acquire()
        except io.FolderLocked as exc:
            errors.append(str(exc))

    with io.FolderLock(tmp_path):
        t = threading.Thread(target=other)
        t.start()
        t.join()
    assert len(errors) == 1 and "another thread of this process" in errors[0]
    assert f"pid {os.getpid()}" in errors[0] and os.fspath(tmp_path) in errors[0]
    assert not (tmp_path / io.LOCK_NAME).exists()


def test_a_live_holders_lock_is_refused_and_a_dead_ones_taken_over(tmp_path, caplog):
    import json
    import socket

    path = tmp_path / io.LOCK_NAME
    live = {"pid": os.getppid(), "host": socket.gethostname(), "started": 0.0}
    path.write_text(json.dumps(live))
    with pytest.raises(io.FolderLocked) as info:
        io.FolderLock(tmp_path).acquire()
    assert os.fspath(tmp_path) in str(info.value) and f"pid {os.getppid()}" in str(info.value)
    assert json.loads(path.read_text()) == live  # not ours: left alone
    path.write_text(json.dumps({**live, "pid": _dead_pid()}))
    with io.FolderLock(tmp_path):
        assert json.loads(path.read_text())["pid"] == os.getpid()
    assert "removing the stale lock" in caplog.text and not path.exists()
