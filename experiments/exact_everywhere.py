"""Exact everywhere (issue 16, item 4): the exact route over the stability map extended to
omega1/omega = 1e5 and zeta1 = 5, each cell against an independent stiff solve.

    python experiments/exact_everywhere.py [--out experiments/results] [--quick] [--plot-only]

Scene: experiments/stability_map.py's (the reference scene with the clamped Kelvin-Voigt
contact over 2 periods), for omega1/omega from 10 to 1e5 and zeta1 from 0.01 to 5. The exact
route runs with its defaults and `throw=False` (its status is recorded); the reference is
`jaxdamper.paper.reference.piecewise_reference` (scipy Radau with events and an analytic
Jacobian, written from the physics, not from jaxdamper's matrices) at rtol 1e-10, atol 1e-11
(an atol of 1e-12 made Radau take 84 s instead of 1.4 s at omega1/omega = 1e4, zeta1 = 1,
for a final state 2e-12 apart).
Per cell: the exact route's status, its contacts and the reference's, the final state's
difference relative to max|z|, the RMS of x1's relative difference, and the seconds of each
(the exact route's after its one compilation). A reference that runs past `--budget` seconds
is stopped and the cell recorded as unchecked. Writes exact_everywhere.json and
exact_everywhere.png.
"""

import math
import time

import numpy as np

import jaxdamper as jd
from jaxdamper.paper.reference import piecewise_reference
from jaxdamper.paper.reproduce import clearance_scene
from _common import Stopwatch, load_json, parser, pyplot, save_figure, save_json

jd.configure_xla_cpu()

W = 2 * math.pi
T1 = 2.0
RTOL, ATOL = 1e-10, 1e-11


def scene(ratio, zeta1):
    return clearance_scene(0.05, 0.5 / W, T1, ratio=ratio, zeta1=zeta1)


class _OverBudget(Exception):
    pass


def reference(ratio, zeta1, budget):
    m, w1 = 0.05, ratio * W
    deadline = time.perf_counter() + budget

    def no_force(t):  # called at every right-hand-side evaluation: the budget's clock
        if time.perf_counter() > deadline:
            raise _OverBudget
        return 0.0

    return piecewise_reference(1.0, 2 * 0.01 * W, W**2, 1.0, 1.0, 1.0, no_force, T1, m, 0.5 / W,
                               ("clamped", m * w1**2, 2 * m * zeta1 * w1), [0.0], [1.0], 0.0, 1.0, rtol=RTOL,
                               atol=ATOL, method="Radau")


def main(out, quick, budget):
    ratios = [10, 1000, 10_000, 100_000] if quick else [10, 30, 100, 300, 1000, 3000, 10_000, 30_000, 100_000]
    zetas = [0.01, 1.0, 5.0] if quick else [0.01, 0.05, 0.2, 0.5, 1.0, 2.0, 5.0]
    route = jd.Exact()
    jd.simulate(scene(10, 0.01), route, n_save=2, throw=False)  # compile once
    cells = []
    for ratio in ratios:
        for z1 in zetas:
            cell = {"omega1_over_omega": ratio, "zeta1": z1}
            sw = Stopwatch()
            tr = jd.simulate(scene(ratio, z1), route, n_save=2, throw=False)
            status = jd.RESULTS[tr.result] or "ok"
            cell["exact"] = {"status": status, "seconds": sw.seconds, "events": int(tr.n_events),
                             "contacts": int(tr.impacts.count), "rms_x1": float(tr.rms_x1)}
            sw = Stopwatch()
            try:
                ref = reference(ratio, z1, budget)
            except _OverBudget:
                cell["reference"] = {"status": f"over the budget of {budget:g} s"}
            else:
                rms = math.sqrt(ref["int_x1_sq"] / T1)
                cell["reference"] = {"status": "ok", "seconds": sw.seconds, "contacts": len(ref["starts"]),
                                     "rms_x1": rms}
                if status == "ok":
                    ours = np.array([float(tr.x1[-1]), float(tr.v1[-1]), float(tr.x2[-1]), float(tr.v2[-1])])
                    theirs = np.array([ref["q"][0], ref["p"][0], ref["x2"], ref["v2"]])
                    cell["state_error"] = float(np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs)))
                    cell["rms_error"] = abs(float(tr.rms_x1) - rms) / rms
                    cell["same_contacts"] = int(tr.impacts.count) == len(ref["starts"])
            cells.append(cell)
            print(f"omega1/omega {ratio:7d} zeta1 {z1:5.2f}: exact {status[:50]} ({cell['exact']['seconds']:.2f} s, "
                  f"{cell['exact']['contacts']} contacts), reference {cell['reference']['status']}"
                  + (f" ({cell['reference']['seconds']:.0f} s, {cell['reference']['contacts']} contacts)"
                     if cell["reference"]["status"] == "ok" else "")
                  + (f", state {cell['state_error']:.1e}, rms {cell['rms_error']:.1e}" if "state_error" in cell else ""),
                  flush=True)
    checked = [c for c in cells if "state_error" in c]
    summary = {
        "cells": len(cells),
        "exact_ok": sum(c["exact"]["status"] == "ok" for c in cells),
        "checked": len(checked),
        "worst_state_error": max((c["state_error"] for c in checked), default=None),
        "worst_rms_error": max((c["rms_error"] for c in checked), default=None),
        "contacts_differ": [[c["omega1_over_omega"], c["zeta1"]] for c in checked if not c["same_contacts"]],
    }
    print(summary)
    save_json(out, "exact_everywhere.json",
              {"rtol_reference": RTOL, "atol_reference": ATOL, "t1": T1, "summary": summary, "cells": cells})
    chart(cells, ratios, zetas, out)


def chart(cells, ratios, zetas, out):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4.6))
    grid = np.full((len(zetas), len(ratios)), np.nan)
    for c in cells:
        i, j = zetas.index(c["zeta1"]), ratios.index(c["omega1_over_omega"])
        if "state_error" in c:
            grid[i, j] = math.log10(max(c["state_error"], 1e-16))
            label = f"{c['state_error']:.0e}\n{c['exact']['contacts']}/{c['reference']['contacts']}"
        elif c["exact"]["status"] != "ok":
            label = "raised"
        else:
            label = "no ref."
        ax.text(j, i, label, ha="center", va="center", fontsize=6)
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", vmin=-13, vmax=-5)
    fig.colorbar(im, ax=ax, label="log10 final-state difference / max|z|")
    ax.set_xticks(range(len(ratios)), [f"{r:g}" for r in ratios], fontsize=7)
    ax.set_yticks(range(len(zetas)), [f"{z:g}" for z in zetas], fontsize=7)
    ax.set_xlabel("omega1 / omega"), ax.set_ylabel("zeta1")
    ax.set_title("exact route against Radau (rtol 1e-10); text: difference, contacts exact/reference", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out, "exact_everywhere.png", dpi=110)


if __name__ == "__main__":
    p = parser(__doc__, plot_only=True)
    p.add_argument("--budget", type=float, default=900.0, help="seconds per reference solve (default %(default)s)")
    a = p.parse_args()
    if a.plot_only:
        cells = load_json(a.out, "exact_everywhere.json")["cells"]
        chart(cells, sorted({c["omega1_over_omega"] for c in cells}), sorted({c["zeta1"] for c in cells}), a.out)
    else:
        main(a.out, a.quick, a.budget)
