"""Helpers for tests that run a second process beside the test."""


def stop(proc):
    """Kill ``proc`` if it is still running, reap it and close its output pipes."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    proc.stdout.close()
    proc.stderr.close()
