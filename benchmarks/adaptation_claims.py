"""The iLQG-LD reproduction claims R1, R3, R4 over seeds and field sizes.

The claims are those of the iLQG-LD papers' abstracts (Mitrovic, Klanke & Vijayakumar
2008, 2010): iLQG-LD matches iLQG's accuracy (R1) and compensates a dynamic perturbation
online (R3), and removing the field leaves an aftereffect (R4). The numeric pass
criteria below are project choices, not values from the papers.

Runs the default adaptation study (Kawato arm, constant perpendicular field,
the ``gp-lwpr`` learner) for several (seed, field magnitude) pairs and prints one JSON object with,
per run, the figures the claims are judged on and whether each criterion
holds, plus the range of every figure over the runs:

- R1: last baseline trial's executed cost / analytic-plan cost (<= 1.05) and
  endpoint error (<= 1 cm);
- R3: first field trial's oracle gap (>= 1 cm) and endpoint error (>= 3 x the
  last baseline trial's); last field trial's oracle gap / first field trial's
  (<= 0.25), endpoint error (<= 5 mm), cost / oracle cost (<= 1.1);
- R4: first washout trial's deviation from the null-field path (opposite sign
  to the first field trial's, |.| >= 1 cm) and the last washout trial's
  deviation / the first's (<= 0.3 in magnitude).

This is a measurement, not a timing; each run is a full adaptation study. The slow
tests in ``tests/test_adaptation.py`` assert the same criteria.

Usage: ``python benchmarks/adaptation_claims.py [--seeds 0 1 2] [--forces 2 1.5 3]
[--learner KIND | --study lwpr_adaptation | prior_adaptation | plant_derivatives]``
(every seed at the first force, then
seed ``seeds[0]`` at the other forces; ``--study`` starts from a study file or
shipped study instead of the default, e.g. ``lwpr_adaptation``, the papers'
LWPR-only learner with its trust region; ``--learner`` only swaps
``learner.kind`` and keeps the study's loop settings).
"""
from __future__ import annotations

import argparse
import json
import warnings

from scenarios import claim_figures


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--forces", type=float, nargs="+", default=[2.0, 1.5, 3.0])
    parser.add_argument("--learner", default=None,
                        help="learner.kind to use instead of the default (e.g. lwpr)")
    parser.add_argument("--study", default=None,
                        help="study file or shipped study name to start from instead of the "
                             "default (e.g. prior_adaptation)")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")

    from pathlib import Path

    import scenarios
    from scenarios.cli import _study_path
    from scenarios._study import FieldSpec, Study

    pairs = [(s, args.forces[0]) for s in args.seeds]
    pairs += [(args.seeds[0], f) for f in args.forces[1:]]
    base = (Study.default("adaptation", "kawato") if args.study is None
            else scenarios.load_study(_study_path(Path(args.study))))
    runs = []
    for seed, force in pairs:
        study = base.replace(seed=seed, field=FieldSpec("constant", force))
        if args.learner is not None:
            study = study.replace(learner={"kind": args.learner})
        res = scenarios.run_adaptation(study)
        runs.append({"seed": seed, "force_n": force, "learner": study.learner.kind,
                     **claim_figures(res)})
    keys = [k for k in runs[0] if k not in ("seed", "force_n", "learner", "holds")]
    summary = {k: [min(r[k] for r in runs), max(r[k] for r in runs)] for k in keys}
    holds = {k: sum(r["holds"][k] for r in runs) for k in runs[0]["holds"]}
    print(json.dumps({"runs": runs, "range": summary, "holds_in_runs": holds,
                      "n_runs": len(runs)}, indent=2))


if __name__ == "__main__":
    main()
