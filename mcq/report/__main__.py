"""``python -m mcq.report experiment=exp3``: the report of an experiment's logged runs.

Arguments are ``key=value`` like the training command's overrides:

- ``experiment``: the tag value the runs carry (exp1, exp2, exp3 or any overlay's tag);
- ``study``: instead of ``experiment``, an Optuna study's name (e.g. ``tuned-fm3``);
- ``tracking.uri``: the MLflow store (default as for runs: ``$MLFLOW_TRACKING_URI`` or
  ``sqlite:///mlflow.db`` in the current folder);
- ``tracking.experiment``: the MLflow experiment the report's own run goes to (``mcq-reports``);
- ``out``: the folder to write (``reports/<experiment>`` or ``reports/study-<name>``);
- ``seed``: the seed of the run drawn in Figs. 2-3 (default: the smallest);
- ``log``: log the report to MLflow as well (``true``).

Bad input prints one line naming the key, the value and what is allowed, and exits with 2.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2
KEYS = ("experiment", "study", "tracking.uri", "tracking.experiment", "out", "seed", "log")

__all__ = ["main", "parse_args", "KEYS"]


def parse_args(argv: list[str]):
    from mcq.report.build import ReportError

    args = {
        "tracking.uri": os.environ.get("MLFLOW_TRACKING_URI", "sqlite:///mlflow.db"),
        "tracking.experiment": "mcq-reports",
        "log": "true",
    }
    for a in argv:
        key, eq, value = a.partition("=")
        if not eq:
            raise ReportError("argument", a, f"allowed: key=value with key one of {', '.join(KEYS)}")
        if key not in KEYS:
            raise ReportError(key, value, f"unknown key; allowed: {', '.join(KEYS)}")
        if not value:
            raise ReportError(key, value, "allowed: a non-empty value")
        args[key] = value
    if ("experiment" in args) == ("study" in args):
        given = args.get("experiment", "(missing)")
        raise ReportError(
            "experiment",
            given,
            "allowed: exactly one of experiment=<tag of logged runs, e.g. exp3> or study=<Optuna study name>",
        )
    if "seed" in args:
        try:
            args["seed"] = int(args["seed"])
        except ValueError:
            raise ReportError("seed", args["seed"], "allowed: an integer run seed") from None
    if args["log"] not in ("true", "false"):
        raise ReportError("log", args["log"], "allowed: true, false")
    args["log"] = args["log"] == "true"
    name = args["experiment"] if "experiment" in args else f"study-{args['study']}"
    args.setdefault("out", str(Path("reports") / name))
    return args


def main(argv: list[str] | None = None) -> int:
    from mcq.report.build import ReportError, build_report
    from mcq.report.publish import log_report
    from mcq.report.runs import RunStore
    from mcq.report.study_report import build_study_report
    from mcq.report.tuned import tuned_section

    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parse_args(argv)
        with RunStore(args["tracking.uri"]) as store:
            tuned = tuned_section(store)
            echo = lambda m: print(f"mcq.report: {m}")  # noqa: E731
            if "study" in args:
                report = build_study_report(store, args["study"], Path(args["out"]), tuned=tuned, log=echo)
            else:
                report = build_report(
                    store, args["experiment"], Path(args["out"]), seed=args.get("seed"), tuned=tuned, log=echo
                )
    except ReportError as exc:
        print(f"mcq.report: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for c in report.claims:
        print(f"mcq.report: [{c.verdict}] {c.statement}: {c.measured}")
    if args["log"]:
        rid = log_report(args["tracking.uri"], args["tracking.experiment"], report, Path(args["out"]))
        print(
            f"mcq.report: logged as MLflow run {rid} in experiment '{args['tracking.experiment']}' "
            f"at {args['tracking.uri']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
