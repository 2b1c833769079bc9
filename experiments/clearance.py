"""The clearance (Section 3.2, Fig. 6), and where gradients stop being informative.

    python experiments/clearance.py [--out experiments/results] [--quick]

Scene (the paper's kind: free decay of a lightly damped SDOF with an impact damper): M = 1,
omega = 2 pi, zeta = 0.01, clamped Kelvin-Voigt contact omega1 = 50 omega, zeta1 = 0.1, both
masses released together at v0 = 1 (x2 = 0), horizon 20 periods; mu = 0.02, 0.05, 0.1.

1. Fig. 6: RMS of x1 over [0, t1] against d/A0 (A0: the RMS without the damper), one vmap of
   value-and-gradient over 200 log-spaced clearances (60 with --quick) per mu, on the exact route.
2. Gradient reliability against horizon: `jd.check_gradient` of dRMS/dd at d = 0.5 v0/omega
   for 2, 5, 10, 20 periods; at 20 periods also for the ensemble-averaged objective
   (`jd.ensemble_objective`, v10 +-5%, 16 members: its AD gradient stays spiky) and for the
   Gauss-Hermite smoothed objective (`jd.smoothed_objective`, sigma = 0.1 A0, 8 nodes).
3. Optimal clearance, naive against remedied, from d/A0 = 2, 5, 10: L-BFGS on the 20-period
   RMS (flagged rough by `optimise`'s start check) and Adam on its log-normally smoothed version
   (`jd.smoothed_objective(..., {"d": 0.1}, relative=True)`), each against a dense sweep of the
   same objective over d/A0 in [1, 30].

Writes clearance.json and clearance.png.
"""

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import optax

import jaxdamper as jd
from jaxdamper.paper.reproduce import clearance_scene
from _common import Stopwatch, parser, pyplot, save_figure, save_json

jd.configure_xla_cpu()  # the CLI's XLA:CPU settings, before the first computation (this times things)

W = 2 * math.pi


scene = clearance_scene  # the Fig. 6 scene, shared with `jaxdamper reproduce`


def main(out, quick):
    route = jd.Exact(max_events=768)
    n = 60 if quick else 200
    a0 = float(jd.simulate(scene(0.05, 1e3), route, n_save=2).rms_x1)  # no impact: the bare RMS
    ratios = np.logspace(-1, np.log10(20.0), n)
    fig6 = {"A0": a0, "d_over_A0": ratios.tolist(), "mu": {}}
    for mu in (0.02, 0.05, 0.1):
        f = jd.objective_fn(scene(mu, 0.1), "rms", route)
        vg = jax.jit(jax.vmap(jax.value_and_grad(lambda d: f({"d": d}))))
        with Stopwatch() as sw:
            v, g = vg(jnp.asarray(ratios * a0))
            v.block_until_ready()
        fig6["mu"][str(mu)] = {"rms_over_A0": (np.asarray(v) / a0).tolist(), "drms_dd": np.asarray(g).tolist(),
                               "seconds": sw.seconds}
        best = int(np.argmin(v))
        print(f"mu = {mu}: min RMS/A0 = {float(v[best]) / a0:.3f} at d/A0 = {ratios[best]:.3f} "
              f"({n} clearances with gradients in {fig6['mu'][str(mu)]['seconds']:.1f} s)")

    # 2. gradient reliability against the horizon
    d0 = 0.5 / W
    horizon = []
    for periods in (2.0, 5.0, 10.0, 20.0):
        chk = jd.check_gradient(jd.objective_fn(scene(0.05, d0, periods), "rms", route), {"d": d0})
        horizon.append(dict(periods=periods, ad=chk.ad["d"], fd_1e3=chk.fd_coarse["d"], fd_1e4=chk.fd_fine["d"],
                            worst=chk.worst, informative=chk.informative))
        print(f"{periods:4.0f} periods: dRMS/dd AD {chk.ad['d']:+.4g}, FD(1e-3) {chk.fd_coarse['d']:+.4g}, "
              f"FD(1e-4) {chk.fd_fine['d']:+.4g}: informative = {chk.informative}")
    ens = jd.ensemble_objective(scene(0.05, d0, 20.0), "rms", route, vary="v10", spread=0.05, n=16)
    f20 = jd.objective_fn(scene(0.05, d0, 20.0), "rms", route)
    smooth = jd.smoothed_objective(f20, {"d": 0.1 * a0}, order=8)
    for label, fn in (("ensemble of 16", ens), ("smoothed, sigma = 0.1 A0", smooth)):
        chk = jd.check_gradient(fn, {"d": d0}, rel_steps=(1e-1, 3e-2))
        horizon.append(dict(periods=20.0, remedy=label, ad=chk.ad["d"], fd_1e1=chk.fd_coarse["d"],
                            fd_3e2=chk.fd_fine["d"], worst=chk.worst, informative=chk.informative))
        print(f"20 periods, {label}: AD {chk.ad['d']:+.4g}, FD(0.1) {chk.fd_coarse['d']:+.4g}, "
              f"FD(0.03) {chk.fd_fine['d']:+.4g}: informative = {chk.informative}")

    # 3. optimal clearance: naive against smoothed, each against its own dense sweep
    grid = np.geomspace(1.0, 30.0, 49 if quick else 121) * a0
    sweep_naive = np.asarray(jax.jit(jax.vmap(lambda d: f20({"d": d})))(jnp.asarray(grid)))
    smooth_rel = jd.smoothed_objective(f20, {"d": 0.1}, order=8, relative=True)  # log-normal, 10%
    grid_s = grid[::4]
    sweep_s = np.asarray(jax.jit(jax.vmap(lambda d: smooth_rel({"d": d})))(jnp.asarray(grid_s)))
    runs = []
    for start in (2.0, 5.0, 10.0):
        for name, fn, opt, steps in (("naive L-BFGS", f20, None, 30),
                                     ("smoothed Adam", smooth_rel, optax.adam(0.05), 60)):
            sw = Stopwatch()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", jd.RoughGradientWarning)
                res = jd.optimise(fn, {"d": start * a0}, optimiser=opt, bounds={"d": (0.0, None)}, max_steps=steps)
            runs.append(dict(objective=name, start_over_A0=start, d_over_A0=res.optimum["d"] / a0,
                             value_over_A0=res.value_end / a0, steps=res.steps, reason=res.reason,
                             flagged_rough=bool(caught), seconds=sw.seconds))
            print(f"{name:14s} from d/A0 = {start}: d/A0 = {res.optimum['d'] / a0:.3f}, "
                  f"objective/A0 = {res.value_end / a0:.4f} ({res.reason}; flagged rough: {bool(caught)})")
    best_naive = dict(d_over_A0=float(grid[np.argmin(sweep_naive)] / a0), value_over_A0=float(sweep_naive.min() / a0))
    best_s = dict(d_over_A0=float(grid_s[np.argmin(sweep_s)] / a0), value_over_A0=float(sweep_s.min() / a0))
    print("dense sweep minima: naive", best_naive, "smoothed", best_s)

    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.2))
    for mu_s, rec in fig6["mu"].items():
        ax[0].semilogx(ratios, rec["rms_over_A0"], lw=1, label=f"mu = {mu_s}")
    ax[0].axhline(0.3, color="0.6", ls=":", lw=1, label="70% reduction")
    ax[0].set_xlabel("d / A0"), ax[0].set_ylabel("RMS(x1) / A0"), ax[0].legend(fontsize=8)
    ax[0].set_title("Fig. 6 (exact route, 20 periods)")
    hz = [h for h in horizon if not h.get("remedy")]
    ax[1].semilogy([h["periods"] for h in hz], [max(h["worst"], 1e-12) for h in hz], "o-", label="naive")
    for h, mk in zip([h for h in horizon if h.get("remedy")], ("s", "*")):
        ax[1].semilogy([20.0], [max(h["worst"], 1e-12)], mk, ms=9, label=h["remedy"])
    ax[1].axhline(0.05, color="0.6", ls=":", label="check_gradient rtol")
    ax[1].set_xlabel("horizon (periods)"), ax[1].set_ylabel("AD vs FD disagreement"), ax[1].legend(fontsize=8)
    ax[1].set_title("when dRMS/dd stops being informative")
    ax[2].semilogx(grid / a0, sweep_naive / a0, lw=1, label="RMS, 20 periods (sweep)")
    ax[2].semilogx(grid_s / a0, sweep_s / a0, "o-", ms=3, lw=1, label="smoothed RMS, 10% (sweep)")
    for r in runs:
        naive = r["objective"].startswith("naive")
        ax[2].plot(r["start_over_A0"], np.interp(r["start_over_A0"], grid / a0, sweep_naive / a0), "o",
                   mfc="none", color="0.4", ms=6)
        ax[2].plot(r["d_over_A0"], r["value_over_A0"], "x" if naive else "*", ms=10, color="C3" if naive else "C2")
    ax[2].set_xlabel("d / A0"), ax[2].set_ylabel("RMS / A0"), ax[2].legend(fontsize=8)
    ax[2].set_title("from starts (o): naive L-BFGS (x), smoothed Adam (*)")
    fig.tight_layout()
    save_figure(fig, out, "clearance.png", dpi=110)
    save_json(out, "clearance.json", {"fig6": fig6, "horizon": horizon, "optimise": runs,
                                      "sweep_best_naive": best_naive, "sweep_best_smoothed": best_s})


if __name__ == "__main__":
    a = parser(__doc__).parse_args()
    main(a.out, a.quick)
