"""The iLQG-LD reproduction claims R1, R3, R4 over seeds and fields, as JSON.

The claims are those of the iLQG-LD papers' abstracts (Mitrovic, Klanke & Vijayakumar
2008, 2010): iLQG-LD matches iLQG's accuracy (R1), compensates a dynamic perturbation
online (R3), and removing the field leaves an aftereffect (R4). The criteria and their
figures are those of ``scenarios.claim_figures`` (``scenarios.CLAIM_CRITERIA``).

Runs the default adaptation study (or ``--study``) for every (field, seed) as one sweep
(``scenarios.run_sweep``, product of ``field`` and ``seed``) on a Dask LocalCluster of
``--workers`` processes (default: the CPU count; 0 runs them in this process), each point
on one numba and one BLAS thread, so the figures do not depend on ``--workers``. Prints
one JSON object: per run its figures and which criteria hold (``runs``); per field the
median, minimum and maximum of every figure and the pass count of every criterion
(``per_field``); over all runs the range of every figure (``range``) and the pass counts
(``holds_in_runs``, ``n_runs``). A measurement, not a timing: each run is a full study.
The point folders are kept in ``--out`` (re-running with the same ``--out`` resumes),
else in a temporary folder.

Usage::

    python benchmarks/adaptation_claims.py [--seeds 0-9] [--fields constant:1.5 ... curl:-0.25]
        [--study lwpr_adaptation] [--learner KIND] [--plant PLANT] [--no-motor-noise]
        [--set KEY=VALUE ...] [--workers N] [--out DIR]

``--seeds`` takes integers and ranges ``a-b``; the default fields are the six of the
claims table (constant +-1.5 N, +-3 N, curl +-0.25). The same grid for both learners is
the shipped sweep ``scenarios/studies/claims_sweep.toml`` (``ilqg-ld sweep claims_sweep``).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import warnings
from pathlib import Path

CLAIM_FIELDS = ["constant:1.5", "constant:-1.5", "constant:3", "constant:-3", "curl:0.25",
                "curl:-0.25"]


def _seeds(items):
    out = []
    for item in items:
        lo, sep, hi = str(item).partition("-")
        out += list(range(int(lo), int(hi) + 1)) if sep else [int(item)]
    return out


def claims_sweep(args):
    """The benchmark's runs as a sweep: the product of ``args.fields`` and the seeds."""
    import scenarios
    from scenarios.cli import _assignment, _set_dotted, _study_path

    if args.study is None:
        base = scenarios.Study.default("adaptation", args.plant or "kawato")
    else:
        base = scenarios.load_study(_study_path(Path(args.study)))
        if args.plant:
            base = base.replace(plant=args.plant)
    d = base.to_dict()
    for text in args.set:
        key, value = _assignment(text)
        _set_dotted(d, key, value)
    if args.learner is not None:
        d["learner"] = {**d["learner"], "kind": args.learner}
    if args.no_motor_noise:
        if "noise" not in d:
            raise SystemExit("--no-motor-noise: this version of the studies has no motor noise")
        d["noise"] = {**d["noise"], "enabled": False}
    return scenarios.Sweep(base=d, settings={}, mode="product", source=args.study or "default",
                           axes=(("field", tuple(args.fields)),
                                 ("seed", tuple(_seeds(args.seeds)))))


def _claims(result):
    from scenarios import claim_figures

    return claim_figures(result)  # its gap threshold follows the learner kind


def _summary(runs):
    keys = [k for k, v in runs[0].items() if isinstance(v, float) and k != "wall_time_s"]
    stats = {k: {"median": statistics.median(r[k] for r in runs),
                 "min": min(r[k] for r in runs), "max": max(r[k] for r in runs)} for k in keys}
    holds = {k: sum(r["holds"][k] for r in runs) for k in runs[0]["holds"]}
    return stats, holds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", nargs="+", default=["0-9"])
    parser.add_argument("--fields", nargs="+", default=CLAIM_FIELDS)
    parser.add_argument("--study", default=None,
                        help="study file or shipped study name (e.g. lwpr_adaptation)")
    parser.add_argument("--learner", default=None, help="learner.kind instead of the study's")
    parser.add_argument("--plant", default=None, help="plant instead of the study's")
    parser.add_argument("--no-motor-noise", action="store_true")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a study key, dotted, value in TOML syntax (as ilqg-ld --set)")
    parser.add_argument("--workers", "--jobs", type=int, default=None, dest="workers",
                        help="LocalCluster worker processes (default: the CPU count; 0: run "
                             "in this process); results do not depend on it")
    parser.add_argument("--out", default=None,
                        help="sweep folder to keep (and resume); default a temporary folder")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")

    import scenarios

    sweep = claims_sweep(args)  # a bad option fails here, before any run
    runs = []
    with tempfile.TemporaryDirectory(prefix="adaptation-claims-") as tmp:
        out = Path(args.out) if args.out is not None else Path(tmp)
        report = scenarios.run_sweep(sweep, out, workers=args.workers, progress=False,
                                     say=lambda text: print(text, file=sys.stderr))
        if report["failed"]:
            raise SystemExit(f"points failed: {report['failed']} (see {out}/points/<id>/"
                             f"error.json)")
        for p in sweep.points:
            res = scenarios.StudyResult.load(out / "points" / p.id)
            runs.append({"field": p.axes["field"], "seed": p.axes["seed"],
                         "learner": p.study.learner.kind, "plant": p.study.plant,
                         "wall_time_s": res.config["wall_time_s"], **_claims(res)})
    per_field = {}
    for field in args.fields:
        sel = [r for r in runs if r["field"] == field]
        stats, holds = _summary(sel)
        per_field[field] = {"figures": stats, "holds": holds, "n_runs": len(sel)}
    stats, holds = _summary(runs)
    json.dump({"argv": sys.argv[1:] if argv is None else list(argv), "runs": runs,
               "per_field": per_field,
               "range": {k: [v["min"], v["max"]] for k, v in stats.items()},
               "holds_in_runs": holds, "n_runs": len(runs)}, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
