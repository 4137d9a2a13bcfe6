"""The LWPR cross-function reference data.

The CROSS target of Vijayakumar, D'Souza & Schaal (2005), as in the official LWPR
library's ``matlab/test_lwpr_2D.m``, made deterministic: ``default_rng(20250101)``,
500 uniform draws on [-1, 1]^2 (X_train), then 500 standard normals times 0.1 for the
noise of Y_train; X_test is the noiseless 41 x 41 grid on [-1, 1]^2 (first coordinate
varying slowest). The arrays the official LWPR C library v1.2.6 reference figures were
produced on are stored in ``tests/data/lwpr_cross/*.npy``; :func:`load` reads them and
checks them against their SHA-256, so the fidelity tests never run on silently
different data. :func:`regenerate` is the generator written out: it reproduces the
inputs bit for bit, but the targets only to within an ulp or two, because NumPy's
``exp`` rounds differently on different CPUs.
"""
from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np

NAMES = ("X_train", "Y_train", "X_test", "Y_test")
SHA256 = {
    "X_train": "cb36bd1407a60612aa5d574388dcba98dd8ba74ed75228bf967196cdf3eb4958",
    "Y_train": "39ccc76fb1c3121704cc9c5cbf76f3c5499100d4a32d7ec028415b3b642230fa",
    "X_test": "b58d8b123b038f98def83c8ee14529f440841cbf1c9a92578a70c4f7f38e4c9e",
    "Y_test": "5c566a7dd9681eceb5b930219a7c78ecd1215439023b9bc1d54da5183de96123",
}


def cross(x: np.ndarray) -> np.ndarray:
    """max(exp(-10 x1^2), exp(-50 x2^2), 1.25 exp(-5 (x1^2 + x2^2)))."""
    x1, x2 = x[:, 0], x[:, 1]
    return np.maximum.reduce([np.exp(-10 * x1**2), np.exp(-50 * x2**2),
                              1.25 * np.exp(-5 * (x1**2 + x2**2))])


def regenerate() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(20250101)
    X_train = rng.uniform(-1, 1, size=(500, 2))
    Y_train = (cross(X_train) + 0.1 * rng.standard_normal(500))[:, None]
    g = np.linspace(-1, 1, 41)
    X_test = np.array([(a, b) for a in g for b in g])
    return {"X_train": X_train, "Y_train": Y_train, "X_test": X_test,
            "Y_test": cross(X_test)[:, None]}


def _npy_sha256(arr: np.ndarray) -> str:
    buf = io.BytesIO()
    np.save(buf, arr)
    return hashlib.sha256(buf.getvalue()).hexdigest()


DATA = Path(__file__).resolve().parent / "data" / "lwpr_cross"


def load(folder: Path = DATA) -> tuple[np.ndarray, ...]:
    """(X_train, Y_train, X_test, Y_test) from ``folder``, checksum-verified.

    Raises
    ------
    RuntimeError
        If a file does not match its published SHA-256.
    """
    arrays = {n: np.load(Path(folder) / f"{n}.npy") for n in NAMES}
    bad = [n for n in NAMES if _npy_sha256(arrays[n]) != SHA256[n]]
    if bad:
        raise RuntimeError(f"LWPR cross data ({folder}) do not match the published SHA-256: {bad}")
    return tuple(arrays[n] for n in NAMES)
