"""The 4.1 blend-weight QP: the project's active-set solver against established active-set
solvers, on the same problems in the same run (issue #17). Prints its figures; no assertions
(tests/test_blend_weights.py checks correctness).

    minimise ||g - G w||^2  subject to  sum w = 1, w >= 0                       # thesis 4.1

Problems at this project's sizes: a region of k = 3..8 markers (d = 3k coordinates, mm) on a
face-like patch, n = 5..20 prototypes (a rest face plus smooth expression offsets of 0-8 mm),
targets inside the prototypes' hull (a random mixture), just outside (+0.5 mm per coordinate)
and outside (+3 mm, an edit beyond the range), in equal numbers; fixed seed.

Solvers, each given the same (Q, b) (G centred, as in blend_weights._quadratic_terms):
  active_set  facedetail.synthesis.blend_weights.solve_simplex_qp (the project's, NumPy/LAPACK)
  daqp        simplex_qp(solver="daqp"): DAQP (dual active set, C) with the project's adapter,
              its KKT certificate and the active_set redo of an uncertified solve, i.e. what
              solver="daqp" (the default) costs per solve
  daqp raw    the bare daqp.solve call (constraint arrays prebuilt): the library's floor
  quadprog    Goldfarb-Idnani (C/Fortran), if installed; it needs a positive definite Hessian,
              so it gets Q + 1e-12 max(diag Q) I (the objective it solves differs by that)

Per solve: the median of ``--repeat`` interleaved timings of each instance; the table gives
the median and the 90th percentile of those over the instances. Objective differences are
taken against active_set: relative to its objective (targets outside the hull, where it is not
~0) and relative to the problem's scale s = mean squared distance of the prototypes from their
mean (all targets; inside the hull the optimum is 0 up to rounding).

Run: python benchmarks/blend_qp.py [--instances 300] [--repeat 15] [--seed 0]
"""

from __future__ import annotations

import argparse
import gc
from functools import partial

import numpy as np
from timing import median_seconds

from facedetail.synthesis.blend_weights import (
    DAQP_SETTINGS,
    _daqp_constraints,
    _objective,
    _quadratic_terms,
    blend_weights,
    simplex_qp,
    solve_simplex_qp,
    solve_simplex_qp_daqp,
)

CASES = (("inside", 0.0), ("near", 0.5), ("outside", 3.0))


def make_problem(rng, case_noise):
    """One region's QP: G (3k, n) mm, g (3k,) mm."""
    n = int(rng.integers(5, 21))
    k = int(rng.integers(3, 9))
    # k markers on a 95 mm sphere, within ~30 mm of the patch centre
    theta0, phi0 = rng.uniform(-0.9, 0.9), rng.uniform(-0.6, 0.6)
    theta = theta0 + rng.normal(scale=0.15, size=k)
    phi = phi0 + rng.normal(scale=0.15, size=k)
    rest = 95.0 * np.column_stack([np.sin(theta) * np.cos(phi), np.sin(phi), np.cos(theta) * np.cos(phi)])
    protos = [rest]
    for _ in range(n - 1):  # an expression: a smooth displacement around a random centre
        centre = rest[rng.integers(k)] + rng.normal(scale=10.0, size=3)
        falloff = np.exp(-np.linalg.norm(rest - centre, axis=1) / 30.0)
        protos.append(rest + falloff[:, None] * rng.normal(scale=4.0, size=3)
                      + rng.normal(scale=0.3, size=rest.shape))
    G = np.array(protos).reshape(n, -1).T  # (3k, n)
    g = G @ rng.dirichlet(np.full(n, 0.3)) + rng.normal(scale=case_noise, size=G.shape[0])
    return G, g


def _daqp_raw(Q, b):
    import daqp

    A, upper, lower, sense = _daqp_constraints(Q.shape[0])
    return daqp.solve(Q, -b, A, upper, lower, sense, **DAQP_SETTINGS)[0]


def _quadprog(Q, b):
    import quadprog

    m = Q.shape[0]
    C = np.column_stack([np.ones(m), np.eye(m)])
    lo = np.concatenate([[1.0], np.zeros(m)])
    return quadprog.solve_qp(Q + 1e-12 * float(np.diag(Q).max()) * np.eye(m), b, C, lo, 1)[0]


def _solvers():
    out = {"active_set": lambda Q, b: solve_simplex_qp(Q, b)[0],
           "daqp": lambda Q, b: simplex_qp(Q, b, solver="daqp")[0],
           "daqp raw": _daqp_raw}
    try:
        import quadprog  # noqa: F401

        out["quadprog"] = _quadprog
    except ImportError:
        pass
    return out


def _on_simplex(x):
    w = np.maximum(np.asarray(x, dtype=np.float64), 0.0)
    return w / w.sum()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instances", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    solvers = _solvers()
    names = list(solvers)
    per = max(1, args.instances // len(CASES))
    t = {s: [] for s in names}
    rel_obj = {s: 0.0 for s in names[1:]}
    rel_scale = {s: 0.0 for s in names[1:]}
    uncertified = {"active_set": 0, "daqp": 0}
    iters, full = [], {"active_set": [], "daqp": []}
    warm = {"active_set": [], "daqp": []}
    sizes = []
    gc.disable()
    try:
        for case, noise in CASES:
            for _ in range(per):
                G, g = make_problem(rng, noise)
                sizes.append(G.shape)
                Q, b = _quadratic_terms(G, g, 0.0, 0.0, None)
                centre = G.mean(axis=1)
                Gc, gc_ = G - centre[:, None], g - centre
                s = float(np.sum(Gc**2)) / G.shape[1]
                ref = solve_simplex_qp(Q, b)
                iters.append(ref[1])
                uncertified["active_set"] += not ref[4]
                uncertified["daqp"] += not solve_simplex_qp_daqp(Q, b)[4]
                f_ref = _objective(Gc, gc_, ref[0], 0.0, 0.0, None)
                for name in names[1:]:
                    f = _objective(Gc, gc_, _on_simplex(solvers[name](Q, b)), 0.0, 0.0, None)
                    rel_scale[name] = max(rel_scale[name], abs(f - f_ref) / s)
                    if case != "inside" and f_ref > 1e-6 * s:
                        rel_obj[name] = max(rel_obj[name], abs(f - f_ref) / f_ref)
                # interleaved: every solver sees the same load
                acc = {s_: [] for s_ in names}
                for _ in range(args.repeat):
                    for name, fn in solvers.items():
                        acc[name].append(median_seconds(partial(fn, Q, b), 1))
                for name, times in acc.items():
                    t[name].append(float(np.median(times)))
                for name, times in full.items():  # the whole call (checks, centring, objective)
                    times.append(median_seconds(partial(blend_weights, G, g, solver=name), args.repeat))
                if case == "outside":  # the next drag step of an edit, warm-started
                    step = g + rng.normal(scale=0.3, size=g.shape)
                    Qs, bs = _quadratic_terms(G, step, 0.0, 0.0, None)
                    warm["active_set"].append(median_seconds(partial(solve_simplex_qp, Qs, bs, w0=ref[0]),
                                                    args.repeat))
                    warm["daqp"].append(median_seconds(partial(simplex_qp, Qs, bs, solver="daqp", w0=ref[0]),
                                              args.repeat))
    finally:
        gc.enable()

    d = np.array([sz[0] for sz in sizes])
    n = np.array([sz[1] for sz in sizes])
    print(f"4.1 blend-weight QP: {len(sizes)} instances ({per} per case: "
          f"{', '.join(c for c, _ in CASES)}), seed {args.seed}, n = {n.min()}-{n.max()} prototypes, "
          f"d = {d.min()}-{d.max()}")
    print(f"  active_set iterations: median {np.median(iters):.0f}, p90 {np.percentile(iters, 90):.0f}, "
          f"max {max(iters)}; not certified: active_set {uncertified['active_set']}, "
          f"daqp {uncertified['daqp']} (redone by active_set in blend_weights)")
    print(f"  {'solver':<11} {'median us':>10} {'p90 us':>8} {'ours/theirs (median)':>21} "
          f"{'ours/theirs (p90 of per-instance)':>34}")
    ours = np.array(t["active_set"])
    for name in names:
        tt = np.array(t[name])
        ratio = ours / tt
        extra = "" if name == "active_set" else (f"{np.median(ours) / np.median(tt):>21.1f} "
                                                 f"{np.percentile(ratio, 90):>34.1f}")
        print(f"  {name:<11} {np.median(tt) * 1e6:>10.1f} {np.percentile(tt, 90) * 1e6:>8.1f} {extra}")
    for name in names[1:]:
        print(f"  max objective difference vs active_set, {name:<9}: {rel_obj[name]:.2e} of the objective "
              f"(targets outside), {rel_scale[name]:.2e} of the problem scale s (all)")
    for name, v in full.items():
        print(f"  blend_weights(solver={name!r}) whole call: median {np.median(v) * 1e6:.1f} us, "
              f"p90 {np.percentile(v, 90) * 1e6:.1f} us")
    wa, wd = np.median(warm["active_set"]), np.median(warm["daqp"])
    print(f"  warm-started drag step (outside targets): active_set median {wa * 1e6:.1f} us, "
          f"daqp {wd * 1e6:.1f} us, ratio {wa / wd:.1f}")
    target = np.median(ours) / np.median(t["daqp"])
    print(f"  issue #17 target ours <= 2x theirs per solve: {'met' if target <= 2 else 'not met'} "
          f"(active_set / daqp = {target:.1f}x at the median)")


if __name__ == "__main__":
    main()
