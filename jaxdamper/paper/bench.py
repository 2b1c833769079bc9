"""Work-precision: error against the exact route versus wall time per trajectory, every method.

    jaxdamper bench [--quick] [--out DIR]      (prints the table)
    python experiments/bench_work_precision.py [--quick] [--out experiments/results]

Scenes (experiments/scenes/): 1 `reference` (SDOF free decay, unclamped Kelvin-Voigt, 20
periods), 1c `reference_clamped` (the same, clamped), 2 `forced` (harmonic forcing near
resonance, 50 periods), 3 `table1_beam` (the Table 1 cantilever, 4 modes, 0.05 N s at the tip,
0.2 s; its error is in the tip RMS, and its baselines are scipy with events on the scene's own
piecewise-linear model, `scipy_model_run`; the hybrid and smooth routes do not take beams).
Methods: jaxdamper exact; hybrid with Tsit5, Dopri5, Dopri8, Kvaerno5;
smooth (Tsit5) at eps = 1e-3 d and 1e-4 d; scipy `solve_ivp` RK45, DOP853, Radau, LSODA on the
discontinuous right-hand side and restarted at events (what a user would otherwise write).
Tolerances rtol = 1e-3 ... 1e-12 (atol = 1e-2 rtol, in m and m/s); --quick: scene 1 only,
rtol 1e-3, 1e-6, 1e-9, and no Radau.

Errors against the exact route: `err_rms` relative error of RMS(x1) over [0, t1], `err_state`
max-norm of the state (x1, v1, x2, v2) at t1 relative to max|v1(0)|. Time: median of repeats
after compilation (`compile_s` is the first call minus one run) of what scipy's runs compute,
the state at t1 and the RMS (for jaxdamper, one jitted function of the scene's parameters,
`jd_timed`). One record per scene, method
and tolerance in work_precision.json; a PNG per run (log-log, one line per method). A method
that fails (step limit, an event lost) is recorded with its message and no error.

Targets (issue 5) are measured in the same process and written to bench_targets.json:
exact-route speed-up over scipy's fastest method at equal or better RMS accuracy (that method's
rtol then loosened to the bar, and the two timed in alternation: `exact_vs_tuned_scipy`), throughput of
a 1000-clearance vmap, value_and_grad / forward cost ratios, compile times.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxdamper as jd
from jaxdamper._contact import unclamped
from jaxdamper._sweep import _shared_names

def scene_dicts() -> dict:
    """The benchmark scenes as scene-file dicts (experiments/scenes/ holds the same files)."""
    ref = json.loads(json.dumps(jd.io.REFERENCE_SCENE))
    clamped = json.loads(json.dumps(ref))
    clamped["name"] = "reference_clamped"
    clamped["damper"]["contact"]["clamped"] = True
    forced = json.loads(json.dumps(ref))
    forced.update(name="forced", comment="Scene 2: the reference scene started at rest and driven at "
                  "resonance, F = 0.2 N at Omega = omega, 50 periods.",
                  initial={"x1": 0.0, "v1": 0.0, "x2": 0.0, "v2": 0.0}, t1=50.0,
                  forcing={"kind": "harmonic", "F": 0.2, "Omega": 2 * math.pi, "phase": 0.0})
    beam = json.loads(json.dumps(jd.io.TABLE1_SCENE))
    beam["name"] = "table1_beam"
    return {"reference": ref, "reference_clamped": clamped, "forced": forced, "table1_beam": beam}


def scenes(quick):
    d = scene_dicts()
    names = ["reference"] if quick else list(d)
    return {n: jd.io.scene_from_dict(d[n]) for n in names}


# ---------------------------------------------------------------- scipy baselines
def have_scipy() -> bool:
    """Whether scipy (the `baseline` extra) is installed; without it `run` leaves its methods out."""
    try:
        import scipy.integrate  # noqa: F401
    except ImportError:
        return False
    return True


def _params(scene):
    st, dm = scene.structure, scene.damper
    law = dm.contact
    clamped = isinstance(law, jd.Clamped)
    kv = unclamped(law)
    f = scene.forcing
    F, Om, ph = (float(f.F), float(f.Omega), float(f.phase)) if isinstance(f, jd.Harmonic) else (0.0, 0.0, 0.0)
    return dict(M=float(st.M), w=float(st.omega), z=float(st.zeta), mu=float(dm.mu), h=0.5 * float(dm.d),
                w1=float(kv.omega1), z1=float(kv.zeta1), clamped=clamped, F=F, Om=Om, ph=ph)


def _rhs(p, regime=None):
    """The SDOF impact damper with the RMS integral as a fifth state. regime None: the
    discontinuous right-hand side (contact decided inside); 0/1/-1: the regime's smooth field."""
    M, w, z, mu, h, w1, z1 = p["M"], p["w"], p["z"], p["mu"], p["h"], p["w1"], p["z1"]
    k1, c1 = w1**2, 2 * z1 * w1

    def f(t, y):
        x1, v1, x2, v2 = y[0], y[1], y[2], y[3]
        yr, vr = x2 - x1, v2 - v1
        fc = 0.0
        s = regime
        if s is None:
            s = 1 if yr > h else (-1 if yr < -h else 0)
        if s != 0:
            delta, ddelta = s * yr - h, s * vr
            fc = k1 * delta + c1 * ddelta  # per unit impact mass, pushes the mass back
            if p["clamped"] and regime is None:
                fc = max(fc, 0.0)
            fc = s * fc
        a1 = -2 * z * w * v1 - w * w * x1 + mu * fc + p["F"] / M * math.cos(p["Om"] * t + p["ph"])
        a2 = -fc
        return [v1, a1, v2, a2, x1 * x1]

    return f


def scipy_run(scene, method, rtol, events):
    from scipy.integrate import solve_ivp

    p = _params(scene)
    t1 = float(scene.t1)
    y = [float(v) for v in scene.initial.as_array()] + [0.0]
    atol = 1e-2 * rtol
    if not events:
        sol = solve_ivp(_rhs(p), (0.0, t1), y, method=method, rtol=rtol, atol=atol)
        if sol.status != 0:
            raise RuntimeError(sol.message)
        return np.asarray(sol.y[:, -1]), int(sol.nfev)
    h = p["h"]
    k1, c1 = p["w1"] ** 2, 2 * p["z1"] * p["w1"]

    def regime_of(y):
        yr = y[2] - y[0]
        if yr > h:
            return 1
        if yr < -h:
            return -1
        return 0

    t, nfev, r = 0.0, 0, regime_of(y)
    for _ in range(10_000):
        if r == 0:
            def enter_r(t, y):
                return (y[2] - y[0]) - h

            def enter_l(t, y):
                return -(y[2] - y[0]) - h

            enter_r.terminal = enter_l.terminal = True
            enter_r.direction = enter_l.direction = 1
            evs = [enter_r, enter_l]
        else:
            s = r

            def leave(t, y, s=s):
                delta = s * (y[2] - y[0]) - h
                if p["clamped"]:
                    return k1 * delta + c1 * s * (y[3] - y[1])
                return delta

            leave.terminal, leave.direction = True, -1
            evs = [leave]
        sol = solve_ivp(_rhs(p, r), (t, t1), y, method=method, rtol=rtol, atol=atol, events=evs)
        nfev += int(sol.nfev)
        if sol.status == -1:
            raise RuntimeError(sol.message)
        y = list(sol.y[:, -1])
        t = float(sol.t[-1])
        if sol.status == 0 or t >= t1:
            return np.asarray(y), nfev
        if r == 0:
            r = 1 if len(sol.t_events[0]) else -1
        else:
            r = 0
    raise RuntimeError("more than 10000 segments")


# ---------------------------------------------------------------- jaxdamper
def scipy_model_run(scene, method, rtol):
    """scipy `solve_ivp` with terminal events on the scene's own piecewise-linear model
    (`_model.linear_model`: z' = A_r z per regime, guards min of two linear forms, resets):
    the baseline for scenes the SDOF right-hand side above does not cover (the beam).
    Returns (x1, v1, x2, v2, integral of the output squared) at t1, and the evaluations."""
    from scipy.integrate import solve_ivp

    from .._model import linear_model

    mdl = linear_model(scene)
    A, pieces, sign, valid = (np.asarray(getattr(mdl, k)) for k in ("A", "pieces", "sign", "valid"))
    target, reset = np.asarray(mdl.target), np.asarray(mdl.reset)
    c_tip, c_x1, c_v1 = (np.asarray(getattr(mdl, k)) for k in ("c_tip", "c_x1", "c_v1"))
    n = A.shape[1]
    t1 = float(scene.t1)
    z = np.asarray(mdl.z0, dtype=float)
    t, r, acc, nfev = 0.0, 0, 0.0, 0
    for _ in range(100_000):
        Ar = A[r]

        def f(t, y, Ar=Ar):
            zz = y[:n]
            return np.concatenate([Ar @ zz, [(c_tip @ zz) ** 2]])

        events = []
        for g in range(2):
            if valid[r, g]:
                def ev(t, y, r=r, g=g):
                    zz = y[:n]
                    return sign[r, g] * min(pieces[r, g, 0] @ zz, pieces[r, g, 1] @ zz)
                ev.terminal, ev.direction = True, -1
                events.append((g, ev))
        sol = solve_ivp(f, (t, t1), np.concatenate([z, [acc]]), method=method, rtol=rtol, atol=1e-2 * rtol,
                        events=[e for _, e in events])
        nfev += int(sol.nfev)
        if sol.status == -1:
            raise RuntimeError(sol.message)
        y = sol.y[:, -1]
        z, acc, t = y[:n], y[n], float(sol.t[-1])
        if sol.status == 0:
            break
        fired = [g for (g, _), te in zip(events, sol.t_events) if len(te)]
        g = fired[0]
        z = reset[r, g] @ z
        r = int(target[r, g])
        if t >= t1:
            break
    return np.array([c_x1 @ z, c_v1 @ z, z[2], z[3], acc]), nfev


def jd_route(method, rtol, eps_rel, scene):
    import diffrax

    atol = 1e-2 * rtol if rtol else None
    method = method.removeprefix("jaxdamper ")
    if method == "exact":
        # the replay scans max_events steps whatever the count: size it to the scene (134
        # events in scene 1, 296 in scene 2)
        return jd.Exact(max_events=512 if float(scene.t1) > 25 else 256)
    solver = {"Tsit5": diffrax.Tsit5(), "Dopri5": diffrax.Dopri5(), "Dopri8": diffrax.Dopri8(),
              "Kvaerno5": diffrax.Kvaerno5()}[method.split()[-1]]
    if method.startswith("hybrid"):
        return jd.Hybrid(solver=solver, rtol=rtol, atol=atol, max_steps=100_000)
    return jd.Smooth(eps=eps_rel * float(scene.damper.d), solver=solver, rtol=rtol, atol=atol)


def error_message(err):
    """The line of an error that says what went wrong (equinox errors start with stack banners)."""
    lines = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
    for ln in lines:
        if "RuntimeError:" in ln:
            return ln.split("RuntimeError:", 1)[1].strip()
    for ln in lines:
        if any(w in ln for w in ("route", "step", "max_", "Argument", "event", "tolerance")) and "stack" not in ln \
                and not ln.startswith(("return ", "tr, ", "File ")):
            return ln
    return lines[-1] if lines else repr(err)


def time_it(fn, repeats):
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    med = statistics.median(ts)
    return out, med, max(first - med, 0.0)


def jd_timed(scene, route, rms="rms_x1"):
    """A call that computes what scipy's runs return, the state at t1 and the RMS, as one jitted
    function of the scene's parameters (passed as arguments, so nothing is folded at compile
    time), and brings those five numbers to the host. Timing `simulate` instead would add the
    host-side cost of a whole `Trajectory` (some 30 arrays, and equinox's pytree handling) that
    scipy's runs do not pay."""
    import equinox as eqx

    route = route.prepare(scene)  # what simulate does outside jit (under this jit it could not)
    scene = jax.tree_util.tree_map(lambda x: jnp.asarray(x) if isinstance(x, float) else x, scene)
    dyn, static = eqx.partition(scene, eqx.is_array)

    @jax.jit
    def final(dyn):
        tr = jd.simulate(eqx.combine(dyn, static), route, n_save=2)
        return jnp.stack([tr.x1[-1], tr.v1[-1], tr.x2[-1], tr.v2[-1], getattr(tr, rms), tr.n_events, tr.v1[0]])

    return lambda: np.asarray(final(dyn))


SIZES = {  # rtols, scipy methods, hybrid solvers, smoothing widths, scenes
    "full": ([1e-3, 1e-6, 1e-9, 1e-12], ["RK45", "DOP853", "Radau", "LSODA"], ["Tsit5", "Dopri5", "Dopri8", "Kvaerno5"],
             (1e-3, 1e-4), None),
    "quick": ([1e-3, 1e-6, 1e-9], ["RK45", "DOP853", "LSODA"], ["Tsit5", "Dopri8"], (1e-3, 1e-4), ["reference"]),
    "tiny": ([1e-6, 1e-9, 1e-12], ["DOP853"], ["Tsit5"], (1e-4,), ["reference"]),  # reproduce --quick
}


def run(out, quick=False, log=print, size=None):
    """The benchmark at `size` ("full", "quick" (= `quick=True`), or "tiny": scene 1, DOP853,
    Tsit5 and the exact route only); writes work_precision.json, bench_targets.json and the chart."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    size = size or ("quick" if quick else "full")
    rtols, scipy_methods, hybrid_solvers, eps_rels, only = SIZES[size]
    if not have_scipy():
        log("scipy is not installed: the scipy baselines are left out (pip install 'jaxdamper[baseline]')")
        scipy_methods = []
    quick = size != "full"
    records, exact_ref = [], None
    for sname, scene in scenes(quick).items():
        if only is not None and sname not in only:
            continue
        beam = isinstance(scene.structure, jd.CantileverBeam)
        exact_fn = jd_timed(scene, jd_route("exact", None, None, scene), "rms_tip")
        if sname == "reference":
            exact_ref = exact_fn  # compiled once; the target is timed again in alternation
        y_ex, t_exact, c_exact = time_it(exact_fn, 7)
        rms_ref, z_ref = float(y_ex[4]), y_ex[:4]
        vscale = abs(float(y_ex[6])) or 1.0  # the structure's initial velocity (at the damper on a beam)

        def rec(method, rtol, rms, z, ms, comp, steps, error=None):
            r = dict(scene=sname, method=method, rtol=rtol, err_rms=None, err_state=None, ms_per_trajectory=ms,
                     compile_s=comp, steps=steps)
            if error is None:
                r["err_rms"] = abs(rms - rms_ref) / rms_ref
                r["err_state"] = float(np.max(np.abs(z - z_ref)) / vscale)
            else:
                r["error"] = error
            records.append(r)
            e = "failed: " + error[:60] if error else f"err_rms {r['err_rms']:.2e} err_state {r['err_state']:.2e}"
            log(f"{sname:18s} {method:28s} rtol {rtol!s:7s} {ms:9.2f} ms  {e}")

        rec("jaxdamper exact", None, rms_ref, z_ref, 1e3 * t_exact, c_exact, int(y_ex[5]))
        for solver in [] if beam else hybrid_solvers:  # the beam runs on the exact route only
            for rtol in rtols:
                name = f"jaxdamper hybrid {solver}"
                try:
                    y, t, c = time_it(jd_timed(scene, jd_route(name, rtol, None, scene)), 3)
                    rec(name, rtol, float(y[4]), y[:4], 1e3 * t, c, int(y[5]))
                except Exception as err:  # noqa: BLE001 - a failing method is a result
                    rec(name, rtol, None, None, float("nan"), None, None, error=error_message(err))
        if not beam and not isinstance(scene.damper.contact, jd.Restitution):
            for eps_rel in eps_rels:
                for rtol in rtols[1:]:
                    name = f"jaxdamper smooth Tsit5 eps={eps_rel:g}d"
                    try:
                        y, t, c = time_it(jd_timed(scene, jd_route("smooth Tsit5", rtol, eps_rel, scene)), 3)
                        rec(name, rtol, float(y[4]), y[:4], 1e3 * t, c, None)
                    except Exception as err:  # noqa: BLE001
                        rec(name, rtol, None, None, float("nan"), None, None, error=error_message(err))
        t1 = float(scene.t1)
        for method in scipy_methods:
            for events in (True,) if beam else (True, False):
                name = f"scipy {method} {'events' if events else 'discontinuous'}"
                slow = False
                for rtol in rtols:
                    if slow:
                        rec(name, rtol, None, None, float("nan"), None, None, error="skipped (a looser tolerance took > 30 s)")
                        continue
                    try:
                        t0 = time.perf_counter()
                        run_ = (lambda: scipy_model_run(scene, method, rtol)) if beam else \
                            (lambda: scipy_run(scene, method, rtol, events))
                        y, nfev = run_()
                        t = time.perf_counter() - t0
                        reps = [t]
                        if t < 2.0:
                            for _ in range(2):
                                t0 = time.perf_counter()
                                run_()
                                reps.append(time.perf_counter() - t0)
                        rec(name, rtol, math.sqrt(y[4] / t1), y[:4], 1e3 * statistics.median(reps), 0.0, nfev)
                        slow = t > 30
                    except Exception as err:  # noqa: BLE001
                        rec(name, rtol, None, None, float("nan"), None, None, error=error_message(err))
    (out / "work_precision.json").write_text(json.dumps(records, indent=1))
    targets = measure_targets(records, quick, log, tiny=size == "tiny", exact_fn=exact_ref)
    (out / "bench_targets.json").write_text(json.dumps(targets, indent=1))
    chart(records, out / "work_precision.png")
    return records, targets


def measure_targets(records, quick, log, tiny=False, exact_fn=None):
    """Issue 5's targets, as ratios measured in this process (`tiny`: no sweep, no hybrid
    gradient; `exact_fn`: the reference scene's `jd_timed` exact route, if already compiled)."""
    t = {}
    sc = jd.io.reference_scene()
    ex = next(r for r in records if r["scene"] == "reference" and r["method"] == "jaxdamper exact")
    ok = [r for r in records if r["scene"] == "reference" and r["method"].startswith("scipy") and r["err_rms"] is not None
          and r["err_rms"] <= max(1e-10, ex["err_rms"])]
    if ok:
        best = min(ok, key=lambda r: r["ms_per_trajectory"])
        t["exact_vs_fastest_scipy_at_rms_err_1e-10"] = dict(
            exact_vs_tuned_scipy(sc, best, max(1e-10, ex["err_rms"]), log, exact_fn=exact_fn, looser=min(
                (r["rtol"] for r in records if r["scene"] == "reference" and r["method"] == best["method"]
                 and r["rtol"] > best["rtol"]), default=None)),
            grid=dict(scipy=best["method"], scipy_rtol=best["rtol"], scipy_ms=best["ms_per_trajectory"],
                      exact_ms=ex["ms_per_trajectory"], speedup=best["ms_per_trajectory"] / ex["ms_per_trajectory"]),
            target=100)
    hy = [r for r in records if r["scene"] == "reference" and r["method"].startswith("jaxdamper hybrid")
          and r["err_rms"] is not None]
    sp = [r for r in records if r["scene"] == "reference" and r["method"].startswith("scipy") and r["err_rms"] is not None]
    if hy and sp:
        pairs = []
        for h in hy:
            match = [s for s in sp if s["err_rms"] <= h["err_rms"]]
            if match:
                s = min(match, key=lambda r: r["ms_per_trajectory"])
                pairs.append(dict(hybrid=h["method"], rtol=h["rtol"], err_rms=h["err_rms"], hybrid_ms=h["ms_per_trajectory"],
                                  scipy=s["method"], scipy_rtol=s["rtol"], scipy_ms=s["ms_per_trajectory"],
                                  speedup=s["ms_per_trajectory"] / h["ms_per_trajectory"]))
        t["hybrid_vs_scipy_at_matched_error"] = dict(best=max(pairs, key=lambda p: p["speedup"]) if pairs else None,
                                                     target=10)
    # throughput: a 1000-clearance sweep on the exact route, one device (this process) and
    # sharded over one CPU device per core (a child process: the device count is fixed when
    # the backend starts)
    if not tiny:
        n = 200 if quick else 1000
        t["sweep"] = dict(sweep_throughput(n), target=10_000)
        # the same batch as one vmap (`jd.sweep(vectorize=None)`, a GPU's default), for comparison
        t["sweep_vmap"] = dict(sweep_throughput(n, vectorize=None), target=10_000)
        cores = os.cpu_count() or 1
        if cores > 1:
            t["sweep_sharded"] = dict(sweep_throughput_child(n, cores), target=10_000)
        # the gradient sweep: value and gradient with respect to (d, zeta1, x20) per member
        t["sweep_grad"] = dict(sweep_throughput(n, grad=True), target=2_500)
        t["sweep_grad_vmap"] = dict(sweep_throughput(n, grad=True, vectorize=None), target=2_500)
        # zeta1 and x20 varied along the sweep too, so that no member's work is shared
        t["sweep_grad_varied"] = dict(sweep_throughput(n, grad=True, shared=False), target=2_500)
        if cores > 1:
            t["sweep_grad_sharded"] = dict(sweep_throughput_child(n, cores, grad=True), target=2_500)
    # gradient cost ratio, exact and hybrid
    p = jd.get_params(sc, ["zeta1", "x20", "d"])
    import diffrax

    # forward mode needs diffrax's ForwardMode adjoint on the hybrid route (its default
    # checkpointed adjoint is reverse-only)
    cases = (("exact", jd.Exact(max_events=256), "reverse"), ("exact", jd.Exact(max_events=256), "forward"),
             ("hybrid", jd.Hybrid(), "reverse"), ("hybrid", jd.Hybrid(adjoint=diffrax.ForwardMode()), "forward"))
    # quick: the hybrid's gradient in forward mode only (the mode that meets its target; the
    # reverse mode's compile pushed `bench --quick` past its 3 minutes)
    chosen = cases[1:2] if tiny else [c for c in cases if not (quick and c[0] == "hybrid" and c[2] == "reverse")]
    for label, route, mode in chosen:
        fr = jd.objective_fn(sc, "rms", route)
        fwd = jax.jit(fr)
        if mode == "reverse":
            vg = jax.jit(jax.value_and_grad(fr))
        else:
            vg = jax.jit(lambda q: (fr(q), jax.jacfwd(fr)(q)))
        _, _, cf = time_it(lambda: jax.block_until_ready(fwd(p)), 1)
        _, _, cg = time_it(lambda: jax.block_until_ready(vg(p)), 1)
        # the two calls in alternation, each by its minimum (a median of a few separate
        # repeats moved this ratio by 2x between runs on this machine)
        tfs, tgs = [], []
        calls = 5 if tiny else 15
        for _ in range(calls):
            for f, ts in ((fwd, tfs), (vg, tgs)):
                t0 = time.perf_counter()
                jax.block_until_ready(f(p))
                ts.append(time.perf_counter() - t0)
        tf, tg = min(tfs), min(tgs)
        t[f"grad_{label}_{mode}"] = dict(forward_ms=1e3 * tf, value_and_grad_ms=1e3 * tg, ratio=tg / tf,
                                         ratio_median=statistics.median(tgs) / statistics.median(tfs),
                                         compile_forward_s=cf, compile_grad_s=cg,
                                         timing=f"interleaved, {calls} calls each; minimum (ratio_median beside it)",
                                         target=4 if label == "exact" else 6)
    return _log_targets(sweep_ratios(t), log)


def sweep_ratios(t):
    """Each forward sweep's time per trajectory against scipy's tuned baseline for one
    trajectory at the 1e-10 bar (the exact target's `scipy_ms`, its minimum, timed earlier in
    the same process): issue 16's ratio target of 1000x, added to `t`'s sweep entries as
    `per_trajectory_vs_scipy` (`t` as `measure_targets` builds it or as bench_targets.json holds it)."""
    base = t.get("exact_vs_fastest_scipy_at_rms_err_1e-10", {}).get("scipy_ms")
    for key in ("sweep", "sweep_vmap", "sweep_sharded"):
        if base is not None and key in t:
            t[key]["per_trajectory_vs_scipy"] = dict(ratio=base * t[key]["trajectories_per_s"] / 1e3,
                                                     scipy_ms=base, target=1000)
    return t


def exact_vs_tuned_scipy(sc, best, bar, log, exact_fn=None, looser=None, rounds=5):
    """The exact route against scipy's fastest method at the accuracy bar, fairly: the method's
    rtol loosened from the grid's (in 10^(1/3) steps, up to the next grid rtol `looser`, which
    missed the bar) to the loosest that stays within `bar`, then both timed in alternation
    (`rounds` times one scipy run and ten exact calls), each by its minimum, so that a busy
    minute slows both."""
    method, kind = best["method"].split()[1:3]
    events = kind == "events"
    fe = exact_fn or jd_timed(sc, jd_route("exact", None, None, sc), "rms_tip")
    rms_ref = float(fe()[4])
    rtol, err = best["rtol"], best["err_rms"]
    k_max = round(3 * math.log10((looser or 1e3 * rtol) / rtol)) - 1
    for k in range(k_max, 0, -1):  # loosest first
        r = best["rtol"] * 10 ** (k / 3)
        y, _ = scipy_run(sc, method, r, events)
        e = abs(math.sqrt(y[4] / float(sc.t1)) - rms_ref) / rms_ref
        if e <= bar:
            rtol, err = r, e
            break
    te, ts = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        scipy_run(sc, method, rtol, events)
        ts.append(time.perf_counter() - t0)
        for _ in range(10):
            t0 = time.perf_counter()
            fe()
            te.append(time.perf_counter() - t0)
    out = dict(scipy=best["method"], scipy_rtol=rtol, scipy_err_rms=err, scipy_ms=1e3 * min(ts),
               exact_ms=1e3 * min(te), speedup=min(ts) / min(te), scipy_ms_median=1e3 * statistics.median(ts),
               exact_ms_median=1e3 * statistics.median(te), speedup_median=statistics.median(ts) / statistics.median(te),
               timing=f"interleaved, {rounds} rounds of 1 scipy run and 10 exact calls; minimum (median beside it)")
    log(f"exact vs {best['method']} at rtol {rtol:.2g} (err_rms {err:.1e}): {out['speedup']:.0f}x by minimum, "
        f"{out['speedup_median']:.0f}x by median")
    return out


def sweep_throughput(n, sharded=False, grad=False, vectorize="auto", shared=True):
    """Trajectories per second of an n-clearance sweep of scene 1 on the exact route (RMS
    objective) by `jd.sweep`: on one device, or over every local device (`sharded`). `grad`:
    each member's value and gradient with respect to (d, zeta1, x20), zeta1 and x20 at the
    scene's values (`shared`: the same for every member, which `jd.sweep` passes once; else
    varied from 0.9 to 1.1 times them along the sweep). `vectorize`: `jd.sweep`'s (the default
    runs a CPU's members one at a time; None, one vmap per device)."""
    sc = jd.io.reference_scene()
    params = {"d": np.linspace(0.5, 1.5, n) * float(sc.damper.d)}
    if grad:
        scale = np.ones(n) if shared else np.linspace(0.9, 1.1, n)
        params.update({k: scale * float(v) for k, v in jd.get_params(sc, ["zeta1", "x20"]).items()})
    f = jd.objective_fn(sc, "rms", jd.Exact(max_events=256))
    devices = jax.devices() if sharded else jax.devices()[:1]
    run = lambda: jax.block_until_ready(jd.sweep(f, params, grad=grad, devices=devices, vectorize=vectorize))  # noqa: E731
    _, tsw, csw = time_it(run, 3)
    return dict(n=n, devices=len(devices), grad=sorted(params) if grad else None,
                shared=sorted(_shared_names(params)) if grad else None,
                vectorize=vectorize, seconds=tsw, trajectories_per_s=n / tsw, compile_s=csw)


def sweep_throughput_child(n, devices, grad=False):
    """`sweep_throughput(n, sharded=True, grad=grad)` in a child process with `devices` CPU devices."""
    import subprocess
    import sys

    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}").strip()
    code = ("import json, jaxdamper as jd; jd.configure_xla_cpu(); from jaxdamper.paper import bench; "
            f"print(json.dumps(bench.sweep_throughput({n}, sharded=True, grad={grad})))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _log_targets(t, log):
    for k, v in t.items():
        log(f"target {k}: {json.dumps(v)}")
    return t


def chart(records, path):
    from ..plot import work_precision_figure

    work_precision_figure(records, path)


def table(records):
    lines = [f"{'scene':18s} {'method':34s} {'rtol':>8s} {'ms':>10s} {'err_rms':>10s} {'err_state':>10s}"]
    for r in records:
        e1 = "-" if r["err_rms"] is None else f"{r['err_rms']:.2e}"
        e2 = "-" if r["err_state"] is None else f"{r['err_state']:.2e}"
        lines.append(f"{r['scene']:18s} {r['method']:34s} {r['rtol']!s:>8s} {r['ms_per_trajectory']:10.2f} {e1:>10s} {e2:>10s}")
    return "\n".join(lines)


