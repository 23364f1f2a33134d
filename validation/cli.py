"""Subcommands of validation: ``facedetail score``, ``run`` and ``sweep``."""

from __future__ import annotations

from facedetail.acquisition.methods import METHODS, RUN_METHODS, SPECKLE_RUN_METHODS
from facedetail.commands.synthesize import COMPOSITION_CHOICES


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
    p.add_argument("--method", action="append", help="method to run (repeat; default: "
                                                     f"{', '.join(RUN_METHODS)}, and "
                                                     f"{', '.join(SPECKLE_RUN_METHODS)} on "
                                                     "a capture with speckle frames; all: "
                                                     f"{', '.join(METHODS)})")
    p.add_argument("--no-attribution", action="store_true",
                   help="skip the error-attribution reruns")
    p.add_argument("--workers", type=int, default=0,
                   help="reconstruction processes, the expressions dealt out between them and "
                        "every method run on each (default 0: one per core; 1: all in this "
                        "process)")
    p.add_argument("--relight-expressions", type=int, default=2, metavar="N",
                   help="expressions relit whole through the renderer: the N with the most "
                        "wrinkle texels (default 2; the detail-only relighting covers every "
                        "expression)")
    p.add_argument("--relight-spp", type=int, default=0, metavar="SPP",
                   help="samples per pixel of the whole-result relighting (default 0: the "
                        "capture's render.spp)")
    p.add_argument("--composition", action="append", choices=COMPOSITION_CHOICES,
                   help="a detail map the whole-result relighting also puts on each method's "
                        "head, beside the thesis's NDM (repeat; default: departure; "
                        "facedetail.synthesis.composition)")
    p.add_argument("--head", metavar="PATH",
                   help="a head package (folder with head.toml: see `facedetail head --help`) "
                        "rendered instead of the procedural head; the rig, truth and scoring "
                        "are unchanged")
    p.add_argument("--stereo-pattern", choices=("none", "speckle"), default="none",
                   help="the rig's active-light option (light.stereo_pattern): speckle adds "
                        "one frame per view with a projected random speckle, which the "
                        "stereo_* methods match (default none)")
    p.set_defaults(func=_run)


def register_sweep(sub) -> None:
    p = sub.add_parser("sweep", help="rig and lighting studies over a grid of parameters",
                       description="Run capture, reconstruction and scoring for every "
                                   "combination of the varied parameters, as tasks on Dask; "
                                   "write DIR/table.csv, table.jsonl, plots/ and report.html. "
                                   "Finished tasks in DIR are reused.",
                       epilog="Parameters: light.elevation_deg, light.azimuth_deg, "
                              "light.distance_mm (about the light's target), "
                              "cameras.baseline_deg (each side camera's angle from the center "
                              "one: left -b, right +b; the preset is 20), cameras.distance_mm, "
                              "skin.model (lambert, specular, subsurface), sensor.read_noise, "
                              "sensor.exposure, ambient, or any rig-config field (render.spp, "
                              "cameras.left.fov_deg, ...). Values: V1,V2,... or A:B:N (N "
                              "levels); with --samples also A:B (uniform). See "
                              "validation/studies/sweep_params.py.")
    p.add_argument("--preset", default="default", help="preset: default or tiny (default: default)")
    p.add_argument("--vary", action="append", default=[], metavar="PATH=V1,V2,...",
                   help="a parameter and its values (V1,V2,... or A:B:N); repeat for a grid")
    p.add_argument("--samples", type=int, help="N random samples instead of the full grid")
    p.add_argument("--sample-seed", type=int, default=0, help="seed of --samples (default 0)")
    p.add_argument("--seed", type=int, default=0, help="capture seed (default 0)")
    p.add_argument("--method", action="append", help="method (repeat; default: "
                                                     f"{', '.join(RUN_METHODS)}, and "
                                                     f"{', '.join(SPECKLE_RUN_METHODS)} on "
                                                     "a capture with speckle frames; all: "
                                                     f"{', '.join(METHODS)})")
    p.add_argument("--scheduler", help="tcp://HOST:PORT of an existing Dask cluster (DIR must "
                                       "be visible to its workers), or 'inprocess' to run the "
                                       "tasks one after another here; default: a LocalCluster")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: one "
                                               "per core)")
    p.add_argument("--drjit-threads", type=int, help="Dr.Jit/OpenCV/BLAS threads per worker "
                                                     "(default: cores // workers)")
    p.add_argument("--retries", type=int, default=1, help="retries of a failed task (default 1)")
    p.add_argument("--out", required=True, help="output folder DIR")
    p.set_defaults(func=_sweep)


def _score(args) -> int:
    from validation.score_cli import score_reconstruction

    score_reconstruction(args.dataset, args.recon, args.out)
    return 0


def _run(args) -> int:
    from validation.report.headline import headline_table
    from validation.run import RunOptions, run

    heads = None
    if args.head:                        # read and checked before anything runs
        from synthetic_capture.head_package import load_package
        heads = load_package(args.head)
    opts = RunOptions(preset=args.preset, seed=args.seed,
                      methods=tuple(args.method or ()), attribution=not args.no_attribution,
                      workers=args.workers, relight_expressions=args.relight_expressions,
                      relight_spp=args.relight_spp, heads=heads,
                      **({"compositions": tuple(args.composition)} if args.composition else {}),
                      overrides=({"light": {"stereo_pattern": args.stereo_pattern}}
                                 if args.stereo_pattern != "none" else None))
    result = run(args.out, opts)
    print(headline_table(result["metrics"], result["methods"]))
    print(f"report: {result['report_dir'] / 'report.html'}")
    return 0


def _sweep(args) -> int:
    from validation.studies.sweep import SweepOptions, run_sweep

    opts = SweepOptions(preset=args.preset, seed=args.seed, methods=tuple(args.method or ()),
                        samples=args.samples, sample_seed=args.sample_seed,
                        scheduler=args.scheduler, workers=args.workers,
                        drjit_threads=args.drjit_threads, retries=args.retries)
    result = run_sweep(args.out, args.vary, opts)
    c = result.counts
    print(f"{c['points']} points x {len(result.plan.methods)} methods: {c['ok']} ok, "
          f"{c['failed']} failed ({c['cached']} reused, {c['ran']} run) in "
          f"{result.seconds:.1f} s")
    for row in result.rows:
        if row["status"] != "ok":
            print(f"  failed: point {row['point']} {row['method']}: {row['error']}")
    print(f"table: {result.files['csv']}\nreport: {result.files['html']}")
    return 1 if c["failed"] else 0
