"""Where methods fail: a stability map over contact stiffness and contact damping (issue 5).

    python experiments/stability_map.py [--out experiments/results] [--quick]

Scene: the reference scene (scene 1) with the clamped Kelvin-Voigt contact, shortened to 2
periods, for omega1/omega from 10 to 1e4 and zeta1 from 0.01 to 2. Every method runs at
rtol = 1e-6 (atol 1e-8) against the exact route, and each cell is classed:

- `ok`: relative error in RMS(x1) <= 1e-4 (100 rtol);
- `wrong`: it returned, but the error is larger (a contact tunnelled through or missed, an
  explicit method that stepped over the physics): a silent wrong answer. Impact counts are
  recorded (`count_differs`) but do not decide: a clamped contact that releases and touches
  again with zero force is one impact or two depending on where the steps fall, with
  trajectories that agree to 1e-12;
- `raised`: it stopped with an error (step limit, stiffness) and the message says so.

The exact route is itself checked in every cell: its energy balance residual is recorded
(measured: at most 1.3e-8 E0) and it must agree with an independent tight solve (hybrid Kvaerno5 at rtol 1e-10 with steps of at
most 1/50 of the contact period; where the exact route raises, that solve is the reference). Writes stability_map.json and stability_map.png (one panel per method).
"""

import math

import diffrax
import jax.numpy as jnp
import numpy as np

import jaxdamper as jd
from jaxdamper.paper import bench
from jaxdamper.paper.reproduce import clearance_scene
from _common import Stopwatch, load_json, parser, pyplot, save_figure, save_json

jd.configure_xla_cpu()  # the CLI's XLA:CPU settings, before the first computation (this times things)

W = 2 * math.pi
RTOL = 1e-6


def scene(ratio, zeta1, periods=2.0):
    return clearance_scene(0.05, 0.5 / W, periods, ratio=ratio, zeta1=zeta1)


def jd_methods():
    return {
        "jaxdamper hybrid Tsit5": jd.Hybrid(solver=diffrax.Tsit5(), rtol=RTOL, atol=1e-2 * RTOL),
        "jaxdamper hybrid Kvaerno5": jd.Hybrid(solver=diffrax.Kvaerno5(), rtol=RTOL, atol=1e-2 * RTOL),
        "jaxdamper smooth Tsit5": None,  # eps depends on the scene (1e-4 d), built per cell
    }


def main(out, quick):
    ratios = [10, 100, 1000, 10_000] if quick else [10, 30, 100, 300, 1000, 3000, 10_000]
    zetas = [0.01, 0.2, 2.0] if quick else [0.01, 0.05, 0.2, 0.5, 1.0, 2.0]
    scipy_methods = [("RK45", True), ("RK45", False), ("LSODA", False)] + ([] if quick else [("Radau", True)])
    cells = []
    for ratio in ratios:
        for z1 in zetas:
            sc = scene(ratio, z1)
            cell = {"omega1_over_omega": ratio, "zeta1": z1, "methods": {}}
            sw = Stopwatch()
            cell["exact"] = {}
            try:  # an independent check of the exact route, and the reference where it raises
                period = 2 * math.pi / (ratio * W * math.sqrt(1.05))
                tight = jd.simulate(sc, jd.Hybrid(solver=diffrax.Kvaerno5(), rtol=1e-10, atol=1e-12,
                                                  dtmax=0.02 * period, max_steps=200_000), n_save=2)
                cell["tight_hybrid"] = {"rms_x1": float(tight.rms_x1), "impacts": int(tight.impacts.count)}
            except Exception as err:  # noqa: BLE001
                tight = None
                cell["tight_hybrid"] = {"error": bench.error_message(err)}
            try:
                ex = jd.simulate(sc, jd.Exact(max_events=256), n_save=2)
                e0 = float(ex.energy.structural[0])
                rms_ref, n_ref = float(ex.rms_x1), int(ex.impacts.count)
                cell["exact"] = {"status": "ok", "rms_x1": rms_ref, "impacts": n_ref,
                                 "seconds": sw.seconds,
                                 "energy_residual": float(jnp.max(jnp.abs(ex.energy.residual()))) / e0}
                if tight is not None:
                    cell["exact"]["vs_tight_hybrid"] = abs(float(tight.rms_x1) - rms_ref) / rms_ref
                    if cell["exact"]["vs_tight_hybrid"] > 1e-6:
                        cell["exact"]["status"] = "wrong"
            except Exception as err:  # noqa: BLE001
                cell["exact"] = {"status": "raised", "message": bench.error_message(err)}
                if tight is None:
                    print(f"omega1/omega {ratio} zeta1 {z1}: no reference (exact and tight hybrid both raised)")
                    cells.append(cell)
                    continue
                rms_ref, n_ref = float(tight.rms_x1), int(tight.impacts.count)
            cell["reference"] = "exact" if cell["exact"]["status"] == "ok" else "tight hybrid"

            def record(name, fn, counts):
                sw = Stopwatch()
                try:
                    rms, n = fn()
                    err = abs(rms - rms_ref) / rms_ref
                    cell["methods"][name] = {"status": "wrong" if err > 100 * RTOL else "ok", "err_rms": err,
                                             "impacts": n, "count_differs": bool(counts and n != n_ref),
                                             "seconds": sw.seconds}
                except Exception as err:  # noqa: BLE001 - a failure is a result
                    cell["methods"][name] = {"status": "raised", "message": bench.error_message(err),
                                             "seconds": sw.seconds}

            for name, route in jd_methods().items():
                if route is None:
                    route = jd.Smooth(eps=1e-4 * float(sc.damper.d), rtol=RTOL, atol=1e-2 * RTOL)

                def run(route=route):
                    tr = jd.simulate(sc, route, n_save=2)
                    return float(tr.rms_x1), int(tr.impacts.count)

                record(name, run, counts=not name.startswith("jaxdamper smooth"))
            for method, events in scipy_methods:
                def run_sp(method=method, events=events):
                    y, _ = bench.scipy_run(sc, method, RTOL, events)
                    return math.sqrt(y[4] / float(sc.t1)), None

                record(f"scipy {method} {'events' if events else 'discontinuous'}", run_sp, counts=False)
            cells.append(cell)
            print(f"omega1/omega {ratio:6d} zeta1 {z1:5.2f}: exact {cell['exact']['status']} ({n_ref} impacts, "
                  f"{cell['exact'].get('message', '')[:60]}); "
                  + ", ".join(f"{k.split(' ', 1)[1]}: {v['status']}" for k, v in cell["methods"].items()))
    save_json(out, "stability_map.json", {"rtol": RTOL, "cells": cells})
    chart(cells, ratios, zetas, out)


def chart(cells, ratios, zetas, out):
    plt = pyplot()
    from matplotlib.colors import ListedColormap

    names = ["jaxdamper exact"] + list(next(c for c in cells if c["methods"])["methods"])
    cols = 4
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    colour = {"ok": 0, "raised": 1, "wrong": 2, None: 3}
    cmap = ListedColormap(["#7fc97f", "#fdc086", "#e7298a", "#cccccc"])
    for ax, name in zip(axes.ravel(), names):
        grid = np.zeros((len(zetas), len(ratios)))
        for c in cells:
            i, j = zetas.index(c["zeta1"]), ratios.index(c["omega1_over_omega"])
            if name == "jaxdamper exact":
                m = dict(c["exact"])
                if m.get("status") == "ok" and m.get("vs_tight_hybrid") is None:
                    m["status"], m["label"] = "ok", "ok, unchecked"  # the tight solve failed here
                elif m.get("status") == "ok":
                    m["err_rms"] = m["vs_tight_hybrid"]
                if m.get("status") == "raised" and c.get("reference") is None:
                    m["status"] = "raised"  # nothing resolves this corner (the tight solve fails too)
            else:
                m = c["methods"].get(name, {"status": None})
            grid[i, j] = colour[m["status"]]
            label = m.get("label") or {"raised": "raised", None: "no ref."}.get(m["status"]) or f"{m['err_rms']:.0e}"
            ax.text(j, i, label, ha="center", va="center", fontsize=6)
        ax.imshow(grid, cmap=cmap, vmin=0, vmax=3, origin="lower", aspect="auto")
        ax.set_xticks(range(len(ratios)), [f"{r:g}" for r in ratios], fontsize=7)
        ax.set_yticks(range(len(zetas)), [f"{z:g}" for z in zetas], fontsize=7)
        ax.set_xlabel("omega1 / omega"), ax.set_ylabel("zeta1"), ax.set_title(name, fontsize=9)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    fig.suptitle(f"green ok, orange raised (with a message), pink wrong (silent), grey no reference; rtol {RTOL:g}; "
                 "text: relative error in RMS(x1) (exact: against the tight hybrid solve)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out, "stability_map.png", dpi=110)


if __name__ == "__main__":
    a = parser(__doc__, plot_only=True).parse_args()
    if a.plot_only:
        cells = load_json(a.out, "stability_map.json")["cells"]
        ratios = sorted({c["omega1_over_omega"] for c in cells})
        zetas = sorted({c["zeta1"] for c in cells})
        chart(cells, ratios, zetas, a.out)
    else:
        main(a.out, a.quick)
