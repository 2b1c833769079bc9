"""Command line: `jaxdamper simulate | steady | frf | h2 | sweep | optimise | sensitivity | modes |
reproduce | bench`."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ._trajectory import trajectory_summary as trajectory_summary  # re-exported: its old home


def _routes(method, scene, eps, rtol, atol):
    import jaxdamper as jd

    if method is None:
        return None
    if method == "exact":
        return jd.Exact()
    if method == "hybrid":
        return jd.Hybrid(rtol=rtol, atol=atol)
    d = float(scene.damper.d)
    return jd.Smooth(eps=eps if eps is not None else (1e-4 * d if d > 0 else 1e-6), rtol=rtol, atol=atol)


def cmd_simulate(args):
    import jaxdamper as jd

    scene = jd.io.load_scene(args.scene)
    route = _routes(args.method, scene, args.eps, args.rtol, args.atol)
    if route is None:
        route = jd._simulate.default_route(scene)
    name = type(route).__name__.lower()
    traj = jd.simulate(scene, route, n_save=args.n_save)
    summary = trajectory_summary(traj, scene, name)
    if args.json:
        print(json.dumps(summary))
        return 0
    from . import plot

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plot.trajectory_figure(traj, f"{Path(args.scene).name} ({name})", out / "trajectory.png")
    plot.energy_figure(traj, "energy account", out / "energy.png")
    (out / "summary.json").write_text(json.dumps(summary))
    print(f"{len(summary['impacts'])} impacts, rms_x1 = {summary['rms_x1']:.6g} m; figures in {out}/")
    return 0


def _forced_scene(path):
    import jaxdamper as jd

    scene = jd.io.load_scene(path)
    if not isinstance(scene.forcing, jd.Harmonic):
        raise ValueError(f"{path}: forcing: a steady state needs a harmonic forcing block "
                         '({"kind": "harmonic", "F": ..., "Omega": ..., "phase": ...}), but the scene has none')
    if not isinstance(scene.structure, jd.SDOF):
        raise ValueError(f"{path}: structure.kind: steady states are computed for sdof structures, not {scene.structure.kind}")
    return scene


def _emit(args, out: dict, name: str, draw):
    """`--json`: print `out` and return None. Otherwise write `name`.png (by `draw(path)`) and
    `name`.json into `--out` and return that folder."""
    if args.json:
        print(json.dumps(out))
        return None
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    draw(folder / f"{name}.png")
    (folder / f"{name}.json").write_text(json.dumps(out))
    return folder


def cmd_steady(args):
    """A periodic orbit of a harmonically forced scene (shooting on the exact route)."""
    import jaxdamper as jd

    scene = _forced_scene(args.scene)
    ss = jd.periodic(scene, subharmonic=args.subharmonic, settle=args.settle)
    from . import plot

    folder = _emit(args, ss.as_dict(), "steady",
                   lambda path: plot.orbit_figure(jd.steady_trajectory(scene, ss), ss, scene, path))
    if folder is None:
        return 0
    print(f"period {ss.period:.6g} s, amplitude_x1 {ss.amplitude_x1:.6g} m, {ss.impacts_per_period} impacts "
          f"per period, {'stable' if ss.stable else 'unstable'} (|multiplier| max "
          f"{abs(ss.multipliers[0]):.4g}); figure in {folder}/")
    return 0


def cmd_h2(args):
    """The white-noise mean square of x1: exact in the linear limit, else an ensemble estimate."""
    import jaxdamper as jd

    scene = jd.io.load_scene(args.scene)
    if not isinstance(scene.structure, jd.SDOF):
        raise ValueError(f"{args.scene}: structure.kind: h2 is computed for sdof structures, not {scene.structure.kind}")
    from ._design import _is_linear_limit

    if _is_linear_limit(scene):
        out = {"value": float(jd.h2_variance(scene)), "stderr": 0.0, "method": "lyapunov"}
    else:
        if not isinstance(scene.forcing, jd.WhiteNoise):
            raise ValueError(f"{args.scene}: forcing: an impacting damper's h2 needs a white-noise forcing block "
                             '({"kind": "white-noise", "S0": ...}): its response depends on the noise level')
        est = jd.h2_estimate(scene, members=args.members, horizon=args.horizon, burn_in=args.burn_in,
                             key=args.seed)
        out = {**est.as_dict(), "method": "ensemble"}
    if args.json:
        print(json.dumps(out))
        return 0
    err = f" +- {out['stderr']:.3g} (standard error, {out['members']} members)" if out["method"] == "ensemble" else " (exact)"
    print(f"h2 = sigma_x1^2 k^2/(pi S0 omega) = {out['value']:.6g}{err}")
    return 0


def _band(text, flag, n_default=None):
    parts = text.split(":")
    try:
        if len(parts) == 3:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        elif len(parts) == 2 and n_default is not None:
            lo, hi, n = float(parts[0]), float(parts[1]), n_default
        else:
            raise ValueError
    except ValueError:
        form = "LO:HI:N" if n_default is None else "LO:HI"
        raise ValueError(f"{flag}: must be {form} (e.g. 4:9:101), but is {text!r}") from None
    import math

    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"{flag}: needs 0 < LO < HI (finite, rad/s), but is {text!r}")
    if n < 2:
        raise ValueError(f"{flag}: N must be >= 2, but is {n}")
    return lo, hi, n


def cmd_frf(args):
    """The frequency-response curve of a harmonically forced scene (pseudo-arclength continuation)."""
    import numpy as np

    import jaxdamper as jd

    lo, hi, n = _band(args.Omega, "--Omega")
    scene = _forced_scene(args.scene)
    fr = jd.frequency_response(scene, np.linspace(lo, hi, n), subharmonic=args.subharmonic,
                               settle=args.settle, progress=not (args.json or args.quiet))
    from . import plot

    folder = _emit(args, fr.as_dict(), "frf", lambda path: plot.frf_figure(fr, scene, path))
    if folder is None:
        return 0
    kinds = ", ".join(f"{b['kind']} at {b['Omega']:.4g}" for b in fr.bifurcations) or "none"
    print(f"{len(fr.Omega)} points on {len(fr.branch_ends)} branches; bifurcations: {kinds}; figure in {folder}/")
    return 0


def _names(text, flag):
    from ._optimise import PARAMETERS

    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in PARAMETERS]
    if not names or bad:
        raise ValueError(f"{flag}: unknown parameter {bad[0] if bad else '(none)'}; known: {', '.join(PARAMETERS)}")
    return names


def cmd_modes(args):
    """Natural frequencies, modal masses and the damper's coupling of a beam scene."""
    import numpy as np

    import jaxdamper as jd

    scene = jd.io.load_scene(args.scene)
    if not isinstance(scene.structure, jd.CantileverBeam):
        raise ValueError(f"{args.scene}: `modes` needs a cantilever scene (structure.kind = \"cantilever\")")
    beam = scene.structure
    n = beam.n_modes if args.n is None else args.n
    if n < 1:
        raise ValueError(f"--n: must be >= 1, but is {n}")
    from ._model.beam import beam_modal

    beta, omega, _, Mi, psi0, _ = beam_modal(jd.Scene(beam.with_modes(n), scene.damper, scene.initial, scene.t1))
    omega, psi0, Mi = np.asarray(omega), np.asarray(psi0), float(Mi)
    out = {"n": n, "modes_in_scene": beam.n_modes, "omega": omega.tolist(), "f_hz": (omega / (2 * np.pi)).tolist(),
           "beta_l": beta.tolist(), "modal_mass": [Mi] * n, "psi_x0": psi0.tolist(),
           "mu_eff": (float(scene.damper.m) * psi0**2 / Mi).tolist()}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{n} modes (the scene keeps {beam.n_modes}); modal mass {Mi:.6g} kg each")
        print("  i   beta_i l      omega (rad/s)    f (Hz)      psi(x0)     mu_eff")
        for i in range(n):
            print(f"{i + 1:3d}  {beta[i]:10.6f}  {omega[i]:14.6g}  {omega[i] / (2 * np.pi):10.5g}  "
                  f"{psi0[i]:+10.6f}  {out['mu_eff'][i]:.4g}")
    return 0


def cmd_bench(args):
    """The work-precision benchmark (jaxdamper.bench): writes JSON and a chart, prints the table."""
    try:
        import scipy  # noqa: F401
    except ImportError as err:
        raise ValueError(f"bench compares against scipy, which is not installed (pip install "
                         f"'jaxdamper[baseline]'): {err}") from err
    from .paper import bench

    log = (lambda *a: None) if args.json else (lambda msg: print(msg, file=sys.stderr))  # noqa: E731
    t0 = time.perf_counter()
    records, targets = bench.run(args.out, args.quick, log=log)
    if args.json:
        print(json.dumps({"records": records, "targets": targets, "seconds": time.perf_counter() - t0}))
    else:
        print(bench.table(records))
        print(f"targets: {json.dumps(targets, indent=1)}")
        print(f"wrote {Path(args.out) / 'work_precision.json'} and .png in {time.perf_counter() - t0:.0f} s")
    return 0


def cmd_sensitivity(args):
    import jaxdamper as jd

    from . import _optimise as O

    scene = jd.io.load_scene(args.scene)
    names = _names(args.wrt, "--wrt")
    if args.metric not in O.OBJECTIVES:
        raise ValueError(f"--metric: must be one of {', '.join(O.OBJECTIVES)}, but is {args.metric}")
    route = _routes(args.method, scene, args.eps, args.rtol, args.atol)
    if args.metric == "frf-peak":
        if args.band is None:
            raise ValueError("--band: the frf-peak metric needs the band, --band LO:HI[:N]")
        lo, hi, n = _band(args.band, "--band", n_default=41)
        _forced_scene(args.scene)
        value, grad = jd.frf_peak(scene, (lo, hi), names, n=n)
    else:
        value, grad = O.sensitivity(scene, names, args.metric, route)
    out = {"metric": args.metric, "value": float(value), "gradient": {k: float(v) for k, v in grad.items()},
           "at": {k: float(v) for k, v in O.get_params(scene, names).items()}}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{args.metric} = {out['value']:.6g}")
        for k, v in out["gradient"].items():
            print(f"  d/d{k} = {v:.6g}")
    return 0


def _vary(text):
    """`d=LO:HI:N[,zeta1=LO:HI:N]`: {name: grid} in order."""
    import numpy as np

    from ._optimise import PARAMETERS

    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, _, rng = item.partition("=")
        name = name.strip()
        if name not in PARAMETERS:
            raise ValueError(f"--vary: unknown parameter {name or '(none)'}; known: {', '.join(PARAMETERS)}")
        try:
            lo, hi, n = rng.split(":")
            lo, hi, n = float(lo), float(hi), int(n)
        except ValueError:
            raise ValueError(f"--vary: each item must be name=LO:HI:N (e.g. d=0.02:0.3:100), not {item!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi)) or n < 1:
            raise ValueError(f"--vary: {name} needs finite LO, HI and N >= 1, but is {rng!r}")
        out[name] = np.linspace(lo, hi, n)
    if not 1 <= len(out) <= 2:
        raise ValueError("--vary: give one or two parameters, e.g. d=0.02:0.3:100,zeta1=0.05:0.5:20")
    return out


def cmd_sweep(args):
    """The metric (and its gradient) over a grid of one or two parameters, per-member status."""
    import numpy as np

    import jaxdamper as jd

    from . import _optimise as O

    scene = jd.io.load_scene(args.scene)
    grids = _vary(args.vary)
    names = list(grids)
    if args.metric not in O._TRAJECTORY_OBJECTIVES:
        raise ValueError(f"--metric: must be one of {', '.join(O._TRAJECTORY_OBJECTIVES)}, but is {args.metric}")
    route = _routes(args.method, scene, args.eps, args.rtol, args.atol)
    if args.max_events is not None:
        if args.method not in (None, "exact"):
            raise ValueError(f"--max-events: sizes the exact route's buffer, not the {args.method} route's")
        route = jd.Exact(max_events=args.max_events)
    mesh = np.meshgrid(*grids.values(), indexing="ij")
    params = {k: m.reshape(-1) for k, m in zip(names, mesh)}
    fn = O.objective_fn(scene, args.metric, route, throw=False)
    show = not (args.json or args.quiet)
    res, status = jd.sweep(fn, params, grad=args.grad, throw=False, chunk=args.chunk, progress=show)
    value, grad = res if args.grad else (res, None)
    clean = lambda a: [None if not np.isfinite(x) else float(x) for x in np.asarray(a)]  # noqa: E731
    out = {**{k: v.tolist() for k, v in params.items()}, args.metric: clean(value), "status": status}
    if grad is not None:
        out["gradient"] = {k: clean(grad[k]) for k in names}
    if args.json:
        print(json.dumps(out))
        return 0
    from . import plot

    folder = _emit(args, out, "sweep", lambda path: plot.sweep_figure(out, names, args.metric, path))
    bad = sum(s != "ok" for s in status)
    print(f"{len(status)} members, {bad} failed; figure in {folder}/")
    return 0


def _parse_bounds(text):
    bounds = {}
    for item in filter(None, (t.strip() for t in (text or "").split(","))):
        try:
            name, lo, hi = item.split(":")
            bounds[name] = (float(lo) if lo else None, float(hi) if hi else None)
        except ValueError as err:
            raise ValueError(f"--bounds: each item must be name:lo:hi (either side may be empty), not {item!r}") from err
    return bounds


def cmd_optimise(args):
    import optax

    import jaxdamper as jd

    from . import _optimise as O

    scene = jd.io.load_scene(args.scene)
    names = _names(args.params, "--params")
    if args.objective not in O.OBJECTIVES:
        raise ValueError(f"--objective: must be one of {', '.join(O.OBJECTIVES)}, but is {args.objective}")
    bounds = {"zeta1": (0.0, None), "d": (0.0, None), "mu": (0.0, None), "omega1": (0.0, None),
              "alpha": (0.0, 1.0)}
    bounds = {k: v for k, v in bounds.items() if k in names}
    bounds.update(_parse_bounds(args.bounds))
    route = _routes(args.method, scene, args.eps, args.rtol, args.atol)
    progress = None
    if not args.json and not args.quiet:
        progress = lambda k, v: print(f"  step {k:4d}  {args.objective} = {v:.8g}", file=sys.stderr)  # noqa: E731
    if args.objective == "frf-peak":
        if args.band is None:
            raise ValueError("--band: the frf-peak objective needs the band, --band LO:HI[:N]")
        lo, hi, n = _band(args.band, "--band", n_default=41)
        _forced_scene(args.scene)
        res = jd.minimise_peak(scene, O.get_params(scene, names), (lo, hi), bounds=bounds, n=n,
                               max_steps=args.steps, progress=progress)
        out = {"objective": args.objective, "band": [lo, hi], "optimum": res.optimum,
               "objective_start": res.value_start, "objective_end": res.value_end, "steps": res.steps,
               "converged": res.converged, "reason": res.reason, "history": res.history}
        if args.json:
            print(json.dumps(out))
        else:
            print(f"frf-peak: {res.value_start:.6g} -> {res.value_end:.6g} in {res.steps} steps ({res.reason})")
            for k, v in res.optimum.items():
                print(f"  {k} = {v:.8g}")
        return 0
    fn = O.objective_fn(scene, args.objective, route)
    optimiser = args.optimiser
    if args.smooth is not None:
        if not args.smooth > 0:
            raise ValueError(f"--smooth: the relative smoothing width must be > 0, but is {args.smooth}")
        fn = O.smoothed_objective(fn, {n: args.smooth for n in names}, relative=True)
        optimiser = "adam" if optimiser is None else optimiser  # Stein gradients do not suit a line search
    opt = optax.adam(args.lr) if optimiser == "adam" else optax.lbfgs()
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", O.RoughGradientWarning)
        res = O.optimise(fn, O.get_params(scene, names), optimiser=opt, bounds=bounds, max_steps=args.steps,
                         progress=progress, on_rough=args.on_rough)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    chk = res.gradient_check
    out = {"objective": args.objective, "optimum": res.optimum, "objective_start": res.value_start,
           "objective_end": res.value_end, "steps": res.steps, "converged": res.converged,
           "reason": res.reason, "history": res.history,
           "gradient_check": None if chk is None else {"informative": chk.informative, "worst": chk.worst,
                                                        "ad": chk.ad, "fd_1e-3": chk.fd_coarse,
                                                        "fd_1e-4": chk.fd_fine},
           "smoothed": args.smooth}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{args.objective}: {res.value_start:.6g} -> {res.value_end:.6g} in {res.steps} steps ({res.reason})")
        for k, v in res.optimum.items():
            print(f"  {k} = {v:.8g}")
    return 0


def cmd_reproduce(args):
    """The main job: every covered figure and table of the paper, and report.md (jaxdamper.reproduce)."""
    from .paper import reproduce

    only = None if args.only is None else [n.strip() for n in args.only.split(",") if n.strip()]
    known = [f.__name__ for f in reproduce.SECTIONS]
    if only is not None and (not only or any(n not in known for n in only)):
        raise ValueError(f"--only: sections are {', '.join(known)}, not {args.only!r}")
    sections, seconds = reproduce.run(args.out, quick=args.quick, quiet=args.quiet, only=only)
    if not args.quiet:
        for s in sections:
            print(f"{s.title} ({s.seconds:.0f} s)")
            for q, p, c, _ in s.rows:
                print(f"  {q}: {c}" + (f"  [paper: {p}]" if p != "-" else ""))
        print(f"wrote {Path(args.out) / 'report.md'} and its figures in {seconds:.0f} s")
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="jaxdamper", description="Differentiable impact-damper simulator.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    s = sub.add_parser("simulate", help="simulate a scene file (figures, or --json)")
    s.add_argument("scene", help="scene file (JSON)")
    s.add_argument("--method", choices=["exact", "hybrid", "smooth"], default=None,
                   help="route (default: the cheapest exact one for the scene)")
    s.add_argument("--n-save", type=int, default=1001, help="save times from 0 to t1 inclusive (>= 2)")
    s.add_argument("--json", action="store_true", help="print one JSON object instead of drawing")
    s.add_argument("--out", default="jaxdamper-out", help="folder for figures (without --json)")
    s.add_argument("--rtol", type=float, default=1e-8, help="hybrid/smooth relative tolerance")
    s.add_argument("--atol", type=float, default=1e-10, help="hybrid/smooth absolute tolerance")
    s.add_argument("--eps", type=float, default=None, help="smooth route width in m (default 1e-4 d)")
    s.set_defaults(func=cmd_simulate)
    def numerics(q):
        q.add_argument("--method", choices=["exact", "hybrid", "smooth"], default=None,
                       help="route (default: the cheapest exact one for the scene)")
        q.add_argument("--rtol", type=float, default=1e-8, help="hybrid/smooth relative tolerance")
        q.add_argument("--atol", type=float, default=1e-10, help="hybrid/smooth absolute tolerance")
        q.add_argument("--eps", type=float, default=None, help="smooth route width in m (default 1e-4 d)")
        q.add_argument("--json", action="store_true", help="print one JSON object")

    st = sub.add_parser("steady", help="the periodic orbit of a harmonically forced scene")
    st.add_argument("scene", help="scene file (JSON) with a harmonic forcing block")
    st.add_argument("--subharmonic", type=int, default=1, metavar="K", help="period in forcing periods")
    st.add_argument("--settle", type=int, default=200, help="most transient periods before Newton")
    st.add_argument("--json", action="store_true", help="print one JSON object instead of drawing")
    st.add_argument("--out", default="jaxdamper-out", help="folder for the figure (without --json)")
    st.set_defaults(func=cmd_steady)
    h2 = sub.add_parser("h2", help="white-noise mean square of x1 (exact linear limit, or an ensemble)")
    h2.add_argument("scene", help="scene file (JSON); an impacting damper needs a white-noise forcing block")
    h2.add_argument("--members", type=int, default=16, help="ensemble members (default 16)")
    h2.add_argument("--horizon", type=float, default=None, help="measured seconds per member (default 100 periods)")
    h2.add_argument("--burn-in", type=float, default=None, help="seconds before measuring (default 3/(zeta omega))")
    h2.add_argument("--seed", type=int, default=0, help="random seed (the same seed, the same realisations)")
    h2.add_argument("--json", action="store_true", help="print one JSON object")
    h2.set_defaults(func=cmd_h2)
    fq = sub.add_parser("frf", help="frequency-response curve by continuation in Omega")
    fq.add_argument("scene", help="scene file (JSON) with a harmonic forcing block (its Omega is ignored)")
    fq.add_argument("--Omega", required=True, metavar="LO:HI:N", help="band and spacing in rad/s")
    fq.add_argument("--subharmonic", type=int, default=1, metavar="K", help="period in forcing periods")
    fq.add_argument("--settle", type=int, default=200, help="most transient periods before each branch")
    fq.add_argument("--json", action="store_true", help="print one JSON object instead of drawing")
    fq.add_argument("--quiet", action="store_true", help="no progress bar")
    fq.add_argument("--out", default="jaxdamper-out", help="folder for the figure (without --json)")
    fq.set_defaults(func=cmd_frf)
    sw = sub.add_parser("sweep", help="a metric over a grid of one or two parameters, with per-member status")
    sw.add_argument("scene", help="scene file (JSON)")
    sw.add_argument("--vary", required=True, metavar="NAME=LO:HI:N[,NAME=LO:HI:N]", help="the grid")
    sw.add_argument("--metric", default="rms", help="rms | rms-tip | energy-integral | final-energy")
    sw.add_argument("--grad", action="store_true", help="also the gradient with respect to the varied parameters")
    sw.add_argument("--method", choices=["exact", "hybrid", "smooth"], default=None, help="route (default: the cheapest exact one)")
    sw.add_argument("--max-events", type=int, default=None, help="the exact route's event buffer (default 256)")
    sw.add_argument("--rtol", type=float, default=1e-8, help="hybrid/smooth relative tolerance")
    sw.add_argument("--atol", type=float, default=1e-10, help="hybrid/smooth absolute tolerance")
    sw.add_argument("--eps", type=float, default=None, help="smooth route width in m")
    sw.add_argument("--chunk", type=int, default=1024, help="members evaluated at a time (bounds memory)")
    sw.add_argument("--json", action="store_true", help="print one JSON object instead of drawing")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.add_argument("--out", default="jaxdamper-out", help="folder for the figure (without --json)")
    sw.set_defaults(func=cmd_sweep)
    o = sub.add_parser("optimise", help="gradient-based optimisation of scene parameters (optax)")
    o.add_argument("scene", help="scene file (JSON)")
    o.add_argument("--params", required=True, help="comma-separated names, e.g. zeta1,x20,d")
    o.add_argument("--objective", default="rms",
                   help="rms | energy-integral | final-energy | slow-mode | frf-peak | h2")
    o.add_argument("--band", default=None, metavar="LO:HI[:N]",
                   help="frf-peak: the band in rad/s (and continuation points, default 41)")
    o.add_argument("--optimiser", choices=["lbfgs", "adam"], default=None,
                   help="default lbfgs; adam with --smooth")
    o.add_argument("--smooth", type=float, default=None, metavar="REL",
                   help="optimise the log-normally smoothed objective, relative width REL (long horizons)")
    o.add_argument("--on-rough", choices=["warn", "raise", "ignore"], default="warn",
                   help="what a gradient that disagrees with finite differences at the start gets")
    o.add_argument("--lr", type=float, default=1e-2, help="Adam learning rate")
    o.add_argument("--steps", type=int, default=50, help="maximum optimiser steps")
    o.add_argument("--bounds", default="", help="name:lo:hi,... (zeta1, d, mu, omega1 >= 0 by default)")
    o.add_argument("--quiet", action="store_true", help="no progress lines")
    numerics(o)
    o.set_defaults(func=cmd_optimise)
    be = sub.add_parser("bench", help="work-precision benchmark against scipy (JSON, chart, table)")
    be.add_argument("--quick", action="store_true", help="scene 1 only, three tolerances (a few minutes)")
    be.add_argument("--out", default="jaxdamper-bench", help="output folder")
    be.add_argument("--json", action="store_true", help="print one JSON object")
    be.set_defaults(func=cmd_bench)
    mo = sub.add_parser("modes", help="natural frequencies and modal masses of a beam scene")
    mo.add_argument("scene", help="scene file (JSON) with a cantilever structure")
    mo.add_argument("--n", type=int, default=None, help="number of modes (default: the scene's)")
    mo.add_argument("--json", action="store_true", help="print one JSON object")
    mo.set_defaults(func=cmd_modes)
    g = sub.add_parser("sensitivity", help="gradient of a metric with respect to scene parameters")
    g.add_argument("scene", help="scene file (JSON)")
    g.add_argument("--wrt", required=True, help="comma-separated names, e.g. zeta1,x20,d")
    g.add_argument("--metric", default="rms",
                   help="rms | energy-integral | final-energy | slow-mode | frf-peak | h2")
    g.add_argument("--band", default=None, metavar="LO:HI[:N]",
                   help="frf-peak: the band in rad/s (and continuation points, default 41)")
    numerics(g)
    g.set_defaults(func=cmd_sensitivity)
    r = sub.add_parser("reproduce", help="the main job: the paper's figures and tables, and report.md")
    r.add_argument("--out", default="jaxdamper-out", help="output folder")
    r.add_argument("--quick", action="store_true", help="smaller sweeps, shorter windows (under 5 min)")
    r.add_argument("--quiet", action="store_true", help="no progress bar, print nothing")
    r.add_argument("--only", default=None, help="comma-separated sections (reference, closed_forms, fig3, "
                   "figs4_5, fig6, beam_section, forced_response, work_precision)")
    r.set_defaults(func=cmd_reproduce)
    return p


def main(argv=None):
    from ._config import configure_xla_cpu

    configure_xla_cpu()  # first thing: XLA reads XLA_FLAGS once, when the first computation starts it
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    if getattr(args, "n_save", 2) < 2:
        print(f"error: --n-save must be >= 2, but is {args.n_save}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except (ValueError, TypeError, NotImplementedError, UserWarning) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except Exception as err:  # equinox runtime errors (step limits, overflow) carry our message
        from ._periodic import PeriodicOrbitError

        if isinstance(err, PeriodicOrbitError):
            print(f"error: {err}", file=sys.stderr)
            return 1
        msg = str(err).strip().splitlines()
        text = next((ln for ln in msg if "route" in ln or "Argument" in ln), msg[0] if msg else repr(err))
        print(f"error: {text.strip()}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
