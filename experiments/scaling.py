"""Cost against horizon (number of impacts) and against the number of beam modes (issue 5).

    python experiments/scaling.py [--out experiments/results] [--quick]

1. Exact route on the forced reference scene (scene 2: the contacts go on for the whole run)
   for t1 = 5 ... 80 periods: wall time per trajectory after compilation (median of 3) against
   the number of switches, with the event buffer sized to each horizon. Expected order:
   linear. The search walks a grid of n_grid points per shortest period (free flight: the
   structure's period; contact: the contact's) and root-finds once per switch, and the replay
   does one table lookup chain per switch; switches grow in proportion to t1 here, so the fit
   is cost = c0 + c1 (switches).
2. Exact route on the Table 1 beam over 0.05 s with 1 ... 8 modes (the band rule keeps 4):
   the grid step is 1/32 of the highest retained mode's period, and omega_n grows like
   (2n - 1)^2, so the grid (and the cost) grows like (2n - 1)^2 at a fixed horizon, times the
   state's dimension for the matrix products.

Writes scaling.json and scaling.png.
"""

import statistics

import jax
import numpy as np

import jaxdamper as jd
from jaxdamper.paper import bench
from _common import Stopwatch, parser, pyplot, save_figure, save_json

jd.configure_xla_cpu()  # the CLI's XLA:CPU settings, before the first computation (this times things)


def timed(fn, repeats=3):
    out = fn()
    jax.block_until_ready(out)
    ts = []
    for _ in range(repeats):
        with Stopwatch() as sw:
            jax.block_until_ready(fn())
        ts.append(sw.seconds)
    return out, statistics.median(ts)


def main(out, quick):
    forced = jd.io.scene_from_dict(bench.scene_dicts()["forced"])
    horizon = []
    for periods in ([5, 10, 20] if quick else [5, 10, 20, 40, 80]):
        sc = jd.Scene(forced.structure, forced.damper, forced.initial, float(periods), forced.forcing)
        # the event buffer sized to the horizon (about 6 switches a period, 1.5x headroom): the
        # route's fixed cost grows with max_events (its buffers), so one huge buffer for every
        # horizon would hide the per-switch cost
        route = jd.Exact(max_events=8 * int(np.ceil(9 * periods / 8)))
        tr, t = timed(lambda sc=sc, route=route: jd.simulate(sc, route, n_save=2))
        horizon.append(dict(periods=periods, switches=int(tr.n_events), max_events=route.max_events, seconds=t))
        print(f"forced scene, {periods:3d} periods: {int(tr.n_events):4d} switches, {1e3 * t:8.1f} ms")
    P = np.array([h["periods"] for h in horizon], float)
    S = np.array([h["switches"] for h in horizon], float)
    T = np.array([h["seconds"] for h in horizon])
    # switches grow in proportion to periods here, so one fit term: cost = c0 + c1 * switches
    coef, *_ = np.linalg.lstsq(np.stack([np.ones_like(S), S], 1), T, rcond=None)
    slope = float(np.polyfit(np.log(S), np.log(T), 1)[0])
    print(f"fit: {1e3 * coef[0]:.2f} ms + {1e3 * coef[1]:.4f} ms per switch; log-log slope against switches {slope:.2f}")
    modes = []
    for n in range(1, 5 if quick else 9):
        sc = jd.io.table1_scene(t1=0.05, structure={"modes": n})
        tr, t = timed(lambda sc=sc: jd.simulate(sc, jd.Exact(max_events=256), n_save=2))
        modes.append(dict(modes=n, seconds=t, switches=int(tr.n_events)))
        print(f"beam, {n} modes: {1e3 * t:8.1f} ms per 0.05 s ({int(tr.n_events)} switches)")
    N = np.array([m["modes"] for m in modes], float)
    Tm = np.array([m["seconds"] for m in modes])
    slope_m = float(np.polyfit(np.log(2 * N[1:] - 1), np.log(Tm[1:]), 1)[0])
    print(f"beam: cost ~ (2n - 1)^{slope_m:.2f} (expected about 2 from the grid alone)")
    save_json(out, "scaling.json",
              {"horizon": horizon, "fit_ms_fixed": 1e3 * coef[0], "fit_ms_per_switch": 1e3 * coef[1],
               "loglog_slope_vs_switches": slope, "modes": modes, "loglog_slope_modes_vs_2n_minus_1": slope_m})

    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].loglog(P, 1e3 * T, "o-", label="measured")
    ax[0].loglog(P, 1e3 * (coef[0] + coef[1] * S), "k--", lw=0.8, label="c0 + c1 switches")
    for p_, s_, t_ in zip(P, S, T):
        ax[0].annotate(f"{int(s_)}", (p_, 1e3 * t_), fontsize=7, xytext=(3, -9), textcoords="offset points")
    ax[0].set_xlabel("horizon (periods)"), ax[0].set_ylabel("ms per trajectory"), ax[0].legend(fontsize=8)
    ax[0].set_title("exact route, forced scene (labels: switches)")
    ax[1].loglog(2 * N - 1, 1e3 * Tm, "o-", label="measured")
    ax[1].loglog(2 * N - 1, 1e3 * Tm[1] * ((2 * N - 1) / 3.0) ** 2, "k--", lw=0.8, label="~ (2n - 1)^2")
    ax[1].set_xlabel("2n - 1 (n modes)"), ax[1].set_ylabel("ms per 0.05 s"), ax[1].legend(fontsize=8)
    ax[1].set_title("exact route, Table 1 beam")
    fig.tight_layout()
    save_figure(fig, out, "scaling.png", dpi=110)


if __name__ == "__main__":
    a = parser(__doc__).parse_args()
    main(a.out, a.quick)
