"""Subcommands of validation: ``facedetail score``, ``run`` and ``sweep``."""

from __future__ import annotations

from facedetail.errors import NotImplementedStage


def register_score(sub) -> None:
    p = sub.add_parser("score", help="score a reconstruction against the dataset's truth",
                       description="Compare RECON with DATASET's truth; write report.json and "
                                   "report.html to --out.")
    p.add_argument("dataset")
    p.add_argument("recon")
    p.add_argument("--out", required=True, help="report folder")
    p.set_defaults(func=_score)


def register_run(sub) -> None:
    p = sub.add_parser("run", help="the main job: capture, reconstruct, synthesise, score, report",
                       description="Run everything end to end on a built-in preset.")
    p.add_argument("--preset", default="default", help="preset: default or tiny (default: default)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--out", default="runs/default", help="output folder (default runs/default); "
                                                         "a finished capture there is reused")
    p.add_argument("--method", action="append", help="normal-recovery method to run (repeat; "
                                                     "default: every registered method)")
    p.add_argument("--no-attribution", action="store_true",
                   help="skip the error-attribution reruns")
    p.set_defaults(func=_run)


def register_sweep(sub) -> None:
    p = sub.add_parser("sweep", help="rig and lighting studies over a grid of parameters",
                       description="Run capture, reconstruction and scoring for every "
                                   "combination of the varied parameters.")
    p.add_argument("--preset", default="default")
    p.add_argument("--vary", action="append", default=[], metavar="PATH=V1,V2,...",
                   help="a parameter and its values; repeat for a grid")
    p.add_argument("--samples", type=int, help="N random samples instead of the full grid")
    p.add_argument("--scheduler", help="tcp://HOST:PORT of an existing Dask cluster")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_sweep)


def _score(args) -> int:
    from .score_cli import score_reconstruction

    score_reconstruction(args.dataset, args.recon, args.out)
    return 0


def _run(args) -> int:
    from .run import RunOptions, headline_table, run

    opts = RunOptions(preset=args.preset, seed=args.seed,
                      methods=tuple(args.method or ()), attribution=not args.no_attribution)
    result = run(args.out, opts)
    print(headline_table(result["metrics"], result["methods"]))
    print(f"report: {result['report_dir'] / 'report.html'}")
    return 0


def _sweep(args) -> int:
    raise NotImplementedStage("facedetail sweep is not implemented yet (issue: rig studies)")
