"""The iLQG-LD reproduction claims R1, R3, R4 over seeds and fields, as JSON.

The claims are those of the iLQG-LD papers' abstracts (Mitrovic, Klanke & Vijayakumar
2008, 2010): iLQG-LD matches iLQG's accuracy (R1), compensates a dynamic perturbation
online (R3), and removing the field leaves an aftereffect (R4). The criteria and their
figures are those of ``scenarios.claim_figures`` (``scenarios.CLAIM_CRITERIA``): judged
on blocks of 5 trials, against the references executed with the same motor noise.

Runs the default adaptation study (or ``--study``) for every (field, seed) and prints one
JSON object: per run its figures and which criteria hold (``runs``); per field the median,
minimum and maximum of every figure and the pass count of every criterion
(``per_field``); over all runs the range of every figure (``range``) and the pass counts
(``holds_in_runs``, ``n_runs``). A measurement, not a timing: each run is a full study.

Usage::

    python benchmarks/adaptation_claims.py [--seeds 0-9] [--fields constant:1.5 ... curl:-0.25]
        [--study lwpr_adaptation] [--learner KIND] [--plant PLANT] [--no-motor-noise]
        [--set KEY=VALUE ...] [--jobs N]

``--seeds`` takes integers and ranges ``a-b``; the default fields are the six of the
claims table (constant +-1.5 N, +-3 N, curl +-0.25). Every study runs with one BLAS and
numba thread (set before numpy is imported; other thread counts round the GP fit
differently and move the figures); ``--jobs`` runs studies in that many worker
processes, and the results do not depend on it.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor

CLAIM_FIELDS = ["constant:1.5", "constant:-1.5", "constant:3", "constant:-3", "curl:0.25",
                "curl:-0.25"]


def _seeds(items):
    out = []
    for item in items:
        lo, sep, hi = item.partition("-")
        out += list(range(int(lo), int(hi) + 1)) if sep else [int(item)]
    return out


def _study(args, field, seed):
    from pathlib import Path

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
        d["noise"] = {**d["noise"], "enabled": False}
    d.update(field=field, seed=seed)
    return scenarios.Study.from_dict(d)


def _one(job):
    args, field, seed = job
    warnings.simplefilter("ignore")
    import scenarios
    from scenarios import claim_figures

    study = _study(args, field, seed)
    res = scenarios.run_adaptation(study)
    gap = 0.4 if study.learner.kind == "two-rate-lwpr" else 0.25
    run = {"field": field, "seed": seed, "learner": study.learner.kind,
           "plant": study.plant, "wall_time_s": res.config["wall_time_s"],
           **claim_figures(res, gap_ratio=gap)}
    # one line per finished run on stderr: progress, and the figures if the sweep is cut short
    print(json.dumps(run), file=sys.stderr, flush=True)
    return run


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
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args(argv)
    # one BLAS and numba thread per study, with or without --jobs: the GP fit rounds
    # differently on other thread counts, which moves the figures
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    jobs = [(args, f, s) for f in args.fields for s in _seeds(args.seeds)]
    _study(args, *jobs[0][1:])  # a bad option fails here, before any run
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            runs = list(pool.map(_one, jobs))
    else:
        runs = [_one(j) for j in jobs]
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
