"""The white-noise response of an impact damper against its clearance, at two noise levels.

    python experiments/h2_clearance.py [--quick | --plot-only]   # writes experiments/results/h2_clearance.{json,png}

Structure and damper as in forced_response.py: the reference SDOF (M = 1 kg, omega = 2 pi rad/s,
zeta = 0.01), mu = 0.05, Kelvin-Voigt contact omega1 = 50 omega, zeta1 = 0.5. Force: white noise
of two-sided density S0 (N^2 s/rad), two levels four times apart (bare rms of x1 0.025 m and
0.050 m). For each clearance, `jd.h2_estimate` (16 members, 400 s measured each, a common key
across clearances: common random numbers) gives the normalised mean square
sigma^2 k^2/(pi S0 omega) with its standard error. Beside it: the bare structure, 1/(2 zeta) = 50,
and a tuned mass damper of the same mass at Warburton's H2 tuning (exact, Lyapunov). The
clearance axis is also shown scaled by the bare rms of x1, where an impact damper's response
depends on the noise level only through d/sigma (the model is otherwise linear).
"""

from __future__ import annotations

import math

import numpy as np
from _common import Stopwatch, load_json, parser, pyplot, save_figure, save_json

import jaxdamper as jd
from jaxdamper import analytic

jd.configure_xla_cpu()

W, ZETA, MU = 2 * math.pi, 0.01, 0.05
LEVELS = (1e-3, 4e-3)


def scene(d, S0):
    return jd.Scene(jd.SDOF(M=1.0, omega=W, zeta=ZETA),
                    jd.ImpactDamper(mu=MU, d=d, contact=jd.KelvinVoigt(50 * W, 0.5)),
                    jd.InitialState(), 1.0, jd.WhiteNoise(S0))


def main(out, quick=False):
    ds = np.geomspace(0.005, 0.4, 7 if quick else 14)
    horizon = 100.0 if quick else 400.0
    k, c = W**2, 2 * ZETA * W
    res = {"structure": {"M": 1.0, "omega": W, "zeta": ZETA}, "mu": MU, "contact": {"omega1": 50 * W, "zeta1": 0.5},
           "members": 16, "horizon": horizon, "bare": 1 / (2 * ZETA), "levels": []}
    f_w, z_w = analytic.h2_tmd_optimum(MU)
    tmd = jd.Scene(jd.SDOF(M=1.0, omega=W, zeta=ZETA), jd.ImpactDamper(mu=MU, d=0.0, contact=jd.KelvinVoigt(f_w * W, z_w)),
                   jd.InitialState(), 1.0)
    res["tmd"] = {"f": f_w, "zeta1": z_w, "h2": float(jd.h2_variance(tmd))}
    total = Stopwatch()
    for S0 in LEVELS:
        sigma = math.sqrt(math.pi * S0 / (k * c))
        rows = []
        for d in ds:
            with Stopwatch() as sw:
                est = jd.h2_estimate(scene(float(d), S0), members=16, horizon=horizon, key=0)
            rows.append({"d": float(d), "d_over_sigma": float(d) / sigma, "value": est.value, "stderr": est.stderr,
                         "impacts_per_second": est.impacts_per_second, "seconds": sw.seconds})
            print(f"S0 {S0:g} d {d:.4f} m: {est.value:.3f} +- {est.stderr:.3f} "
                  f"({est.impacts_per_second:.2f} impacts/s, {rows[-1]['seconds']:.1f} s)", flush=True)
        best = min(rows, key=lambda r: r["value"])
        res["levels"].append({"S0": S0, "sigma_bare": sigma, "rows": rows, "best": best,
                              "dt": est.dt, "burn_in": est.burn_in, "spectral_bias": est.spectral_bias})
    res["seconds"] = total.seconds
    save_json(out, "h2_clearance.json", res)
    plot(res, out)


def plot(res, out):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for lev, color in zip(res["levels"], ("C0", "C3")):
        r = lev["rows"]
        for ax, key in zip(axes, ("d", "d_over_sigma")):
            x = [row[key] for row in r]
            ax.errorbar(x, [row["value"] for row in r], yerr=[2 * row["stderr"] for row in r], fmt="o-", ms=3,
                        color=color, capsize=2, label=f"impact damper, S0 = {lev['S0']:g}")
    for ax in axes:
        ax.axhline(res["bare"], color="k", ls=":", label="bare structure, 1/(2 zeta)")
        ax.axhline(res["tmd"]["h2"], color="C2", ls="--", label="TMD, Warburton's H2 tuning")
        ax.set_xscale("log")
        ax.set_ylabel("sigma_x1^2 k^2 / (pi S0 omega)")
        ax.set_ylim(0, 1.1 * res["bare"])
    axes[0].set_xlabel("clearance d (m)")
    axes[1].set_xlabel("d / (bare rms of x1)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("white-noise response (error bars: 2 standard errors)", fontsize=9)
    axes[1].set_title("the same against the clearance over the bare rms", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out, "h2_clearance.png")


if __name__ == "__main__":
    args = parser(__doc__, plot_only=True).parse_args()
    if args.plot_only:
        plot(load_json(args.out, "h2_clearance.json"), args.out)
    else:
        main(args.out, args.quick)
