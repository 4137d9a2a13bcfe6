"""The LWPR kernels of an earlier commit, importable beside the current ones (benchmarks only).

``lwpr_bench.py`` times the current entry points against those of a baseline commit
in the same process (same machine load, same samples, same model state): the
baseline's ``_lwpr_kernels.py`` and ``_lwpr_predict.py`` are taken from git
(``git show``) into a stable folder under the temporary directory, so numba
caches their compilation like any other module.
"""
from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _source(commit, path):
    return subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:{path}"], check=True,
                          capture_output=True, text=True).stdout


def load(commit):
    """(kernels, predict) modules of the LWPR kernels at git ``commit``."""
    full = subprocess.run(["git", "-C", str(ROOT), "rev-parse", commit], check=True,
                          capture_output=True, text=True).stdout.strip()
    tag = full[:12]
    folder = Path(tempfile.gettempdir()) / "ilqg_ld_lwpr_baseline"
    folder.mkdir(exist_ok=True)
    kname, pname = f"lwpr_kernels_{tag}", f"lwpr_predict_{tag}"
    files = {kname: _source(full, "ilqg_ld/learners/_lwpr_kernels.py"),
             pname: _source(full, "ilqg_ld/learners/_lwpr_predict.py").replace(
                 "from ._lwpr_kernels import", f"from {kname} import")}
    for name, text in files.items():
        f = folder / f"{name}.py"
        if not f.exists() or f.read_text() != text:
            f.write_text(text)
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))
    mods = []
    for name in (kname, pname):
        if name not in sys.modules:
            spec = importlib.util.spec_from_file_location(name, folder / f"{name}.py")
            mod = importlib.util.module_from_spec(spec)
            sys.modules[name] = mod
            spec.loader.exec_module(mod)
        mods.append(sys.modules[name])
    return tuple(mods)
