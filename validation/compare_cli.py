"""``facedetail compare``: gate a report against a reference report
(validation/report/regression.py).

    facedetail compare --write-tolerances tol.json seed0/report.json seed1/report.json ...
    facedetail compare reference/report.json new/report.json --tolerances tol.json

The first form derives per-metric tolerances from reports of one scene rendered at several seeds
(``noise_tolerances``); the second lists every metric that moved beyond its tolerance, and exits
1 on a regression.
"""

from __future__ import annotations

import argparse
import math
import sys

from facedetail.errors import FaceDetailError, InputError

USAGE = ("%(prog)s REFERENCE.json REPORT.json [--tolerances FILE]\n"
         "       %(prog)s --write-tolerances OUT REPORT.json REPORT.json [REPORT.json ...] "
         "[--factor F] [--floor [PATTERN=]VALUE]")

DESCRIPTION = """\
Compare REPORT.json with REFERENCE.json (report.json files of facedetail run or score) metric
by metric, and list every metric that moved beyond its tolerance: its name, the reference and
current values, the tolerance, and whether the move is "better" or "worse" (the direction
table of the HTML report: angular errors and _mm distances are better lower, PSNR, SSIM and
under_* shares higher; a metric it does not know is "changed"). Metrics present in the
reference but absent from the report are listed, and new metrics are counted.

Exit status: 0 when there is no regression; 1 on a regression: a metric worse beyond its
tolerance, a metric of unknown direction beyond its tolerance ("changed"), a metric that
disappeared from the report, or a value that is not finite (NaN or infinity); 2 on bad input
(a missing or unreadable file, a JSON that is not a report, a bad tolerance). An improvement
beyond tolerance is listed as "better" but does NOT fail: a gate should not block a change
for being better than expected; update the reference to lock the improvement in.

Tolerances are absolute. Without --tolerances every metric must satisfy
|current - reference| <= 1e-6 x |reference| (compare_reports' default: the renderer is
deterministic, so reports rendered at the same seed agree). With --tolerances FILE, a metric
named in FILE, or matched by one of its glob patterns (the first in the file's order), uses
that tolerance; the others keep the default.

--write-tolerances OUT writes such a FILE from two or more reports of the same scene at
different seeds: tolerance = max(F x (max - min over the reports), floor) per metric present in
every report. Two seeds give unreliable tolerances (the seed-to-seed spread is one heavy-tailed
sample): use five or more, and --floor for shares that sit at 1.0 at every seed."""

EPILOG = """\
recipe:
  facedetail compare --write-tolerances tol.json s0/report.json s1/report.json s2/report.json \\
      s3/report.json s4/report.json --floor '*.under_*=0.01'
  facedetail compare reference/report.json new/report.json --tolerances tol.json"""

#: Floor of every tolerance written by --write-tolerances, unless --floor names another.
DEFAULT_FLOOR = 1e-9
#: New metric names printed in full (the rest are counted).
NEW_NAMES_SHOWN = 10


def register_compare(sub) -> None:
    p = sub.add_parser("compare", help="gate a report against a reference report: list the "
                                       "metrics beyond tolerance, exit 1 on a regression",
                       usage=USAGE, description=DESCRIPTION, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("reports", nargs="+", metavar="REPORT.json",
                   help="REFERENCE.json then REPORT.json; with --write-tolerances: two or more "
                        "reports of one scene at different seeds")
    p.add_argument("--tolerances", metavar="FILE",
                   help="JSON {metric name or glob pattern: absolute tolerance}, as "
                        "--write-tolerances writes it (default: relative 1e-6)")
    p.add_argument("--write-tolerances", metavar="OUT",
                   help="write tolerances from the reports' seed-to-seed spread to OUT "
                        "instead of comparing")
    p.add_argument("--factor", type=float, metavar="F",
                   help="with --write-tolerances: tolerance = F x spread (default 3)")
    p.add_argument("--floor", action="append", metavar="[PATTERN=]VALUE",
                   help="with --write-tolerances: the smallest tolerance, for every metric "
                        f"(VALUE; default {DEFAULT_FLOOR:g}) or for the metrics a glob PATTERN "
                        "matches (repeat)")
    p.set_defaults(func=_compare)


def _compare(args) -> int:
    if args.write_tolerances is not None:
        return _write(args)
    if args.factor is not None or args.floor:
        raise FaceDetailError("--factor and --floor go with --write-tolerances")
    if len(args.reports) != 2:
        raise FaceDetailError(f"expected two files, REFERENCE.json REPORT.json; got "
                              f"{len(args.reports)} (to derive tolerances from reports of "
                              "several seeds, use --write-tolerances OUT)")
    from validation.report.regression import compare_metrics, read_report, read_tolerances

    ref_path, new_path = args.reports
    reference, report = read_report(ref_path), read_report(new_path)
    tolerances = read_tolerances(args.tolerances) if args.tolerances else {}
    c = compare_metrics(report, reference, tolerances)
    print(f"reference: {ref_path}\nreport:    {new_path}")
    print("tolerances: " + (f"{args.tolerances} ({len(tolerances)} entries; other metrics: "
                            "relative 1e-6)" if args.tolerances else "relative 1e-6"))
    regressions, improvements = c.regressions, c.improvements
    width = max([len(m.verdict) for m in c.moves] + [len("missing")])
    for m in regressions:
        print(_move_line(m, width))
    for name, r in c.missing.items():
        print(f"{'missing':<{width}}  {name}: reference {_num(r)}, absent from the report")
    for m in improvements:
        print(_move_line(m, width))
    if c.new:
        shown = ", ".join(c.new[:NEW_NAMES_SHOWN])
        more = f", and {len(c.new) - NEW_NAMES_SHOWN} more" if len(c.new) > NEW_NAMES_SHOWN else ""
        print(f"new: {len(c.new)} metric(s) not in the reference (not checked): {shown}{more}")
    counts = _counts(regressions, c.missing)
    better = (f"; {len(improvements)} better beyond tolerance (listed; improvements do not fail)"
              if improvements else "")
    if c.failed:
        print(f"FAIL: {len(regressions) + len(c.missing)} regression(s) ({counts}) in "
              f"{c.compared + len(c.missing)} reference metrics{better}")
        return 1
    print(f"OK: no regression in {c.compared} metrics{better}")
    return 0


def _write(args) -> int:
    from validation.report.regression import noise_tolerances, read_report, write_tolerances

    if args.tolerances:
        raise FaceDetailError("--tolerances goes with a comparison, not with --write-tolerances")
    if len(args.reports) < 2:
        raise FaceDetailError("--write-tolerances needs two or more reports of one scene at "
                              f"different seeds; got {len(args.reports)}")
    factor = 3.0 if args.factor is None else args.factor
    if not (math.isfinite(factor) and factor > 0):
        raise InputError(None, "--factor", f"expected a number > 0, got {factor:g}")
    floors = _floors(args.floor or [])
    reports = []
    for path in args.reports:
        metrics = read_report(path)
        for name, v in metrics.items():
            if not math.isfinite(v):
                raise InputError(path, f"metrics.{name}", f"expected a finite number to derive "
                                                          f"a tolerance from, got {v}")
        reports.append(metrics)
    tol = noise_tolerances(*reports, factor=factor, floor=floors)
    write_tolerances(args.write_tolerances, tol)
    skipped = len(set().union(*reports)) - len(tol)
    print(f"wrote {args.write_tolerances}: tolerances of {len(tol)} metrics from "
          f"{len(reports)} reports (factor {factor:g})"
          + (f"; {skipped} metric(s) not in every report get none" if skipped else ""))
    if len(reports) == 2:
        print("facedetail compare: warning: tolerances from two seeds are unreliable (an "
              "independent seed often exceeds them); pass five or more reports",
              file=sys.stderr)
    return 0


def _floors(items: list[str]) -> dict[str, float]:
    """--floor values -> noise_tolerances' floor map: the patterns in the given order, then the
    floor of every other metric (a plain VALUE, else DEFAULT_FLOOR)."""
    patterns, every = {}, DEFAULT_FLOOR
    for item in items:
        pattern, sep, text = item.rpartition("=")
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value >= 0) or (sep and not pattern):
            raise InputError(None, "--floor", f"expected VALUE or PATTERN=VALUE with a number "
                                              f"VALUE >= 0, got {item!r}")
        if pattern:
            patterns[pattern] = value
        else:
            every = value
    return {**patterns, "*": every}


def _move_line(m, width: int) -> str:
    from validation.report.regression import direction

    way = direction(m.name)
    why = f"{way} is better" if way else "direction unknown"
    diff = m.value - m.reference
    diff_text = f"diff {diff:+.3g}, " if math.isfinite(diff) else ""
    return (f"{m.verdict:<{width}}  {m.name}: reference {_num(m.reference, m.value)}, "
            f"current {_num(m.value, m.reference)} ({diff_text}tolerance {m.tolerance:.3g}; "
            f"{why})")


def _num(x: float, other: float | None = None) -> str:
    """x to 6 significant digits, or in full where that would print x and ``other`` alike."""
    text = f"{x:.6g}"
    return repr(x) if other is not None and text == f"{other:.6g}" and x != other else text


def _counts(regressions, missing) -> str:
    kinds: dict[str, int] = {}
    for m in regressions:
        kinds[m.verdict] = kinds.get(m.verdict, 0) + 1
    if missing:
        kinds["missing"] = len(missing)
    return ", ".join(f"{n} {k}" for k, n in kinds.items())
