"""How far a gradient through the smooth route can be trusted, against its values.

    python experiments/smooth_gradients.py [--out experiments/results] [--quick]

Two scenes, Kelvin-Voigt unclamped, RMS(x1) objective, both masses released together:

- `short`: M = 1, omega = 5, zeta = 0.015, mu = 0.06, d = 0.07, omega1 = 200, zeta1 = 0.15,
  v0 = 1, t1 = 4 (18 contacts, among them a chatter sequence whose entry speeds fall from 0.49
  to 0.006 m/s and whose peak penetrations fall to 4e-5 m);
- `reference`: the reference scene over one period (4 contacts, none shallow).

For eps/d from 1e-3 to 1e-5 (and 3e-6 without --quick) the smooth route (rtol 1e-10, atol 1e-12,
both checks off) gives the value and reverse-mode gradient with respect to d, x20 and zeta1;
the exact route is the reference. Also recorded: the wall time of one jitted value_and_grad
(after compilation), the accepted steps of the solve, eps over the mean penetration during
contact (what `max_eps_ratio` bounds), eps over the smallest peak penetration of any contact
(from a dense exact trajectory), and the route's own gradient ratio
(`jd.smooth_contact_ratios`); on the short scene the smallest eps is solved again
at rtol 1e-12, which tells the model's gradient error from the solve's. Writes smooth_gradients.json and smooth_gradients.png.
"""

import jax
import jax.numpy as jnp
import numpy as np

import jaxdamper as jd
from _common import Stopwatch, parser, pyplot, save_figure, save_json

NAMES = ["d", "x20", "zeta1"]


def short_scene():
    return jd.Scene(jd.SDOF(M=1.0, omega=5.0, zeta=0.015),
                    jd.ImpactDamper(mu=0.06, d=0.07, contact=jd.KelvinVoigt(200.0, 0.15)),
                    jd.InitialState(v1=1.0, v2=1.0), t1=4.0)


def peak_penetrations(scene, n=200_001):
    """Peak penetration of every contact, from a dense exact trajectory."""
    tr = jd.simulate(scene, jd.Exact(), ts=jnp.linspace(0.0, float(scene.t1), n))
    pen = np.abs(np.asarray(tr.x2 - tr.x1)) - 0.5 * float(scene.damper.d)
    inc = pen > 0
    peaks, start = [], None
    for k, c in enumerate(inc):
        if c and start is None:
            start = k
        if not c and start is not None:
            peaks.append(pen[start:k].max())
            start = None
    if start is not None:
        peaks.append(pen[start:].max())
    return np.array(peaks), float(pen[inc].mean())


def main(out, quick):
    scenes = {"short": short_scene(), "reference": jd.io.reference_scene(t1=1.0)}
    ratios = (1e-3, 3e-4, 1e-4, 3e-5, 1e-5) if quick else (1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6)
    result = {"names": NAMES, "scenes": {}}
    for label, scene in scenes.items():
        d = float(scene.damper.d)
        p0 = jd.get_params(scene, NAMES)
        v_ex, g_ex = jax.jit(jax.value_and_grad(jd.objective_fn(scene, "rms", jd.Exact())))(p0)
        g_ex = {k: float(v) for k, v in g_ex.items()}
        peaks, mean_pen = peak_penetrations(scene)
        rows = []
        for r in ratios:
            eps = r * d
            route = jd.Smooth(eps=eps, rtol=1e-10, atol=1e-12, max_steps=2_000_000, max_eps_ratio=None,
                              max_grad_eps_ratio=None)
            vg = jax.jit(jax.value_and_grad(jd.objective_fn(scene, "rms", route)))
            v, g = vg(p0)
            jax.block_until_ready(g)
            with Stopwatch() as sw:
                v, g = vg(p0)
                jax.block_until_ready(g)
            wall = sw.seconds
            own = jd.smooth_contact_ratios(scene, route)
            g = {k: float(x) for k, x in g.items()}
            scale = max(abs(x) for x in g_ex.values())
            row = dict(eps_over_d=r, value=float(v), value_err=abs(float(v) - float(v_ex)) / float(v_ex),
                       grad=g, grad_err={k: abs(g[k] - g_ex[k]) / abs(g_ex[k]) for k in NAMES},
                       grad_err_max=max(abs(g[k] - g_ex[k]) for k in NAMES) / scale,
                       wall_s=wall, steps=int(own["steps"]),
                       eps_over_mean_pen=eps / mean_pen, eps_over_min_peak=eps / float(peaks.min()),
                       route_mean_ratio=float(own["mean_ratio"]), route_grad_ratio=float(own["grad_ratio"]))
            rows.append(row)
            print(f"{label:9s} eps/d {r:.0e}: value err {row['value_err']:.1e}, grad "
                  + ", ".join(f"{k} {g[k]:+.6g} ({row['grad_err'][k]:.1e})" for k in NAMES)
                  + f"; max err {row['grad_err_max']:.1e}; eps/mean pen {row['eps_over_mean_pen']:.2g}, "
                  f"eps/min peak {row['eps_over_min_peak']:.2g}, route grad ratio {row['route_grad_ratio']:.2g}; "
                  f"{wall:.2f} s, {row['steps']} steps", flush=True)
        if label == "short":
            # the smallest eps again at rtol 1e-12: is the error there the model's or the solve's?
            route = jd.Smooth(eps=ratios[-1] * d, rtol=1e-12, atol=1e-14, max_steps=4_000_000, max_eps_ratio=None,
                              max_grad_eps_ratio=None)
            v, g = jax.jit(jax.value_and_grad(jd.objective_fn(scene, "rms", route)))(p0)
            tight = dict(eps_over_d=ratios[-1], rtol=1e-12, value_err=abs(float(v) - float(v_ex)) / float(v_ex),
                         grad_err={k: abs(float(g[k]) - g_ex[k]) / abs(g_ex[k]) for k in NAMES})
            print(f"{label:9s} eps/d {ratios[-1]:.0e} at rtol 1e-12: value err {tight['value_err']:.1e}, grad err "
                  + ", ".join(f"{k} {tight['grad_err'][k]:.1e}" for k in NAMES), flush=True)
        else:
            tight = None
        result["scenes"][label] = dict(tight=tight, exact_value=float(v_ex), exact_grad=g_ex, peak_penetrations=peaks.tolist(),
                                       mean_penetration=mean_pen, d=d, rows=rows)
    save_json(out, "smooth_gradients.json", result)
    plot(result, out)


def plot(result, out):
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    for label, res in result["scenes"].items():
        rows = res["rows"]
        r = [x["eps_over_d"] for x in rows]
        ls = "-" if label == "short" else "--"
        axes[0].loglog(r, [x["value_err"] for x in rows], "k" + ls + "o", label=f"{label}: value")
        for k, c in zip(result["names"], "rgb"):
            axes[0].loglog(r, [max(x["grad_err"][k], 1e-16) for x in rows], c + ls + ".", label=f"{label}: d/d{k}")
        axes[1].loglog([x["route_grad_ratio"] for x in rows], [x["grad_err_max"] for x in rows], ls + "o",
                       label=label)
        axes[2].loglog(r, [x["wall_s"] for x in rows], ls + "o", label=label)
    axes[0].set(xlabel="eps / d", ylabel="relative error against the exact route", title="values and gradients")
    axes[0].legend(fontsize=7)
    axes[1].axvline(0.05, color="gray", lw=0.8)
    axes[1].set(xlabel="route's gradient ratio (eps over the shallowest contact's peak)",
                ylabel="largest gradient error / largest |gradient|", title="the criterion")
    axes[1].legend()
    axes[2].set(xlabel="eps / d", ylabel="s per value_and_grad (jitted)", title="cost")
    axes[2].legend()
    fig.tight_layout()
    save_figure(fig, out, "smooth_gradients.png", dpi=120)


if __name__ == "__main__":
    a = parser(__doc__).parse_args()
    main(a.out, a.quick)
