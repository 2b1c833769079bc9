"""Gradient-based design of the beam's damper: position x0, clearance d and contact damping
zeta1 together, against a sweep (issue 4).

    python experiments/beam_design.py [--out experiments/results] [--quick]

Scene: Table 1 (`jd.io.table1_scene`, 4 modes by the band rule, clamped Kelvin-Voigt with
K_I = 0.8e5 N/m), 0.05 N s at the tip. Objective: the tip RMS over the first 0.05 s (about 3.4
periods of mode 1, where the response and the contacts are largest), an exact integral on the
exact route. Bounds: x0 in [0.3, 0.6] m (0.6 = the tip), d in [0.1, 5] mm, zeta1 in [0.02, 2].

1. A sweep of the raw objective on a grid (6 x0 x 7 d x 4 zeta1).
2. `check_gradient` at the start points: is the raw gradient informative?
3. L-BFGS (30 steps) on the raw objective and Adam (lr 0.1, 80 steps) on the log-normally
   smoothed objective (5% in each parameter, 2 Gauss-Hermite nodes per parameter, 8
   evaluations per step) from two starts.
4. Line sweeps of the raw objective through each end point along each parameter: an end point
   that is a minimum of the objective agrees with them.

The exact route is looped, not vmapped, here: on the beam the event search dominates, and
under vmap its while loops run every member to the slowest one's count.
Writes beam_design.json and beam_design.png.
"""

import itertools
import warnings

import jax
import numpy as np
import optax

import jaxdamper as jd
from _common import Stopwatch, parser, pyplot, save_figure, save_json

jd.configure_xla_cpu()  # the CLI's XLA:CPU settings, before the first computation (this times things)

BOUNDS = {"x0": (0.3, 0.6), "d": (1e-4, 5e-3), "zeta1": (0.02, 2.0)}


def main(out, quick):
    scene = jd.io.table1_scene(t1=0.05)
    route = jd.Exact(max_events=256)
    f_raw = jd.objective_fn(scene, "rms-tip", route)
    f = jax.jit(f_raw)
    bare = float(jd.simulate(jd.io.table1_scene(t1=0.05, damper={"d": 10.0}), route, n_save=2).rms_tip)
    res = {"bare_rms_tip": bare, "table1_point": {"x0": 0.59, "d": 1e-3, "zeta1": float(scene.damper.contact.law.zeta1)}}
    res["table1_point"]["rms_tip"] = float(f(res["table1_point"] | {}))
    sw = Stopwatch()
    xs = np.linspace(0.35, 0.6, 4 if quick else 6)
    ds = np.geomspace(2e-4, 4e-3, 4 if quick else 7)
    zs = np.array([0.1, 0.3, 0.77, 1.5])
    grid = []
    for x, d, z in itertools.product(xs, ds, zs):
        grid.append(dict(x0=float(x), d=float(d), zeta1=float(z), rms_tip=float(f({"x0": x, "d": d, "zeta1": z}))))
    best = min(grid, key=lambda g: g["rms_tip"])
    res["sweep"] = {"points": grid, "best": best, "seconds": sw.seconds}
    print(f"bare tip RMS {bare:.4e}; Table 1 point {res['table1_point']['rms_tip']:.4e}; sweep best "
          f"{best['rms_tip']:.4e} at x0 {best['x0']:.3f}, d {1e3 * best['d']:.2f} mm, zeta1 {best['zeta1']} "
          f"({len(grid)} points, {res['sweep']['seconds']:.0f} s)")

    smooth = jd.smoothed_objective(f_raw, {"x0": 0.05, "d": 0.05, "zeta1": 0.05}, order=2, relative=True)
    runs = []
    for start in ({"x0": 0.45, "d": 1e-3, "zeta1": 0.3}, {"x0": 0.55, "d": 3e-4, "zeta1": 1.0}):
        chk = jd.check_gradient(f_raw, start)
        for name in ("L-BFGS raw", "Adam smoothed"):
            sw = Stopwatch()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", jd.RoughGradientWarning)
                if name == "L-BFGS raw":
                    r = jd.optimise(f_raw, start, bounds=BOUNDS, max_steps=15 if quick else 30)
                else:
                    r = jd.optimise(smooth, start, optimiser=optax.adam(0.1), bounds=BOUNDS,
                                    max_steps=15 if quick else 80)
            end = {k: float(v) for k, v in r.optimum.items()}
            runs.append(dict(method=name, start=start, end=end, objective_end=r.value_end,
                             raw_at_end=float(f(end)), steps=r.steps, reason=r.reason, flagged_rough=bool(caught),
                             start_check={"ad": chk.ad, "fd_1e-3": chk.fd_coarse, "fd_1e-4": chk.fd_fine,
                                          "informative": chk.informative},
                             seconds=sw.seconds))
            print(f"{name:14s} from {start}: x0 {end['x0']:.4f}, d {1e3 * end['d']:.3f} mm, zeta1 {end['zeta1']:.3f}; "
                  f"raw tip RMS {runs[-1]['raw_at_end']:.4e} ({r.steps} steps, {r.reason}; rough: {bool(caught)}; "
                  f"{runs[-1]['seconds']:.0f} s)")
    # line sweeps of the raw objective through each end point
    for run in runs:
        lines = {}
        for k, (lo, hi) in BOUNDS.items():
            c = run["end"][k]
            vals = np.unique(np.clip(c * np.geomspace(0.7, 1.3, 7 if quick else 13), lo, hi))
            lines[k] = {"values": vals.tolist(), "rms_tip": [float(f(run["end"] | {k: float(v)})) for v in vals]}
        run["lines"] = lines
        run["line_min_gap"] = {k: (run["raw_at_end"] - min(v["rms_tip"])) / run["raw_at_end"] for k, v in lines.items()}
        print(f"{run['method']}: raw objective at the end point above the best line-sweep point by "
              + ", ".join(f"{k} {100 * g:.2f}%" for k, g in run["line_min_gap"].items()))
    res["runs"] = runs
    save_json(out, "beam_design.json", res)

    plt = pyplot()
    fig, ax = plt.subplots(1, 4, figsize=(18, 4))
    for j, z in enumerate(zs):
        for x in xs:
            pts = [g for g in grid if g["zeta1"] == z and g["x0"] == x]
            if j == 2:
                ax[0].semilogx([1e3 * g["d"] for g in pts], [g["rms_tip"] / bare for g in pts], "o-", ms=3,
                               label=f"x0 = {x:.2f}")
    ax[0].set_xlabel("d (mm)"), ax[0].set_ylabel("tip RMS / bare"), ax[0].legend(fontsize=7)
    ax[0].set_title("sweep at zeta1 = 0.77 (Table 1)")
    for i, k in enumerate(BOUNDS):
        for run, mk in zip(runs, ("-", "--", "-.", ":")):
            ln = run["lines"][k]
            ax[i + 1].plot(ln["values"], np.array(ln["rms_tip"]) / bare, mk, lw=1,
                           label=f"{run['method']} from x0 = {run['start']['x0']}")
            ax[i + 1].plot(run["end"][k], run["raw_at_end"] / bare, "k*", ms=8)
        ax[i + 1].set_xlabel(k), ax[i + 1].set_title(f"line sweeps through the end points: {k}")
        ax[i + 1].legend(fontsize=6)
    fig.tight_layout()
    save_figure(fig, out, "beam_design.png", dpi=110)


if __name__ == "__main__":
    a = parser(__doc__).parse_args()
    main(a.out, a.quick)
