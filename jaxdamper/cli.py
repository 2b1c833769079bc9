"""Command line: `jaxdamper simulate | reproduce` (more commands arrive with their issues)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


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


def trajectory_summary(traj, scene, route_name):
    """The JSON contract of `jaxdamper simulate --json`."""
    import numpy as np

    e = traj.energy
    energy = {
        "structural": float(e.structural[-1]),
        "impact_kinetic": float(e.impact_kinetic[-1]),
        "contact_potential": float(e.contact_potential[-1]),
        "dissipated_structure": float(e.dissipated_structure[-1]),
        "dissipated_contact": float(e.dissipated_contact[-1]),
        "external_work": float(e.external_work[-1]),
        "sqrt_E_over_E0": float(np.sqrt(e.structural[-1] / e.structural[0])),
        "balance_residual": float(e.residual()[-1]),
    }
    return {
        "method": route_name,
        "t": np.asarray(traj.ts).tolist(),
        "x1": np.asarray(traj.x1).tolist(),
        "v1": np.asarray(traj.v1).tolist(),
        "x2": np.asarray(traj.x2).tolist(),
        "v2": np.asarray(traj.v2).tolist(),
        "impacts": traj.impacts.as_list(),
        "rms_x1": float(traj.rms_x1),
        "energy": energy,
    }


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


def cmd_reproduce(args):
    """The main job: simulate the reference scene and write its figures and a JSON summary."""
    import jaxdamper as jd

    from . import plot

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    scene = jd.io.reference_scene(t1=5.0) if args.quick else jd.io.reference_scene()
    (out / "reference_scene.json").write_text(json.dumps(jd.io.scene_to_dict(scene), indent=1))
    traj = jd.simulate(scene, jd.Exact(), n_save=2001)
    plot.trajectory_figure(traj, "reference scene, exact route", out / "trajectory.png")
    plot.energy_figure(traj, "reference scene: energy account", out / "energy.png")
    summary = trajectory_summary(traj, scene, "exact")
    brief = {k: summary[k] for k in ("method", "rms_x1", "energy", "impacts")}
    brief["n_impacts"] = len(summary["impacts"])
    brief["seconds"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(brief, indent=1))
    if not args.quiet:
        print(f"reference scene: {brief['n_impacts']} impacts, rms_x1 = {brief['rms_x1']:.6g} m, "
              f"energy balance residual {brief['energy']['balance_residual']:.1e}; wrote {out}/")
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
    r = sub.add_parser("reproduce", help="the main job: reference scene figures and summary")
    r.add_argument("--out", default="jaxdamper-out", help="output folder")
    r.add_argument("--quick", action="store_true", help="a shorter horizon")
    r.add_argument("--quiet", action="store_true", help="print nothing")
    r.set_defaults(func=cmd_reproduce)
    return p


def main(argv=None):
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
    except (ValueError, TypeError, NotImplementedError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except Exception as err:  # equinox runtime errors (step limits, overflow) carry our message
        msg = str(err).strip().splitlines()
        text = next((ln for ln in msg if "route" in ln or "Argument" in ln), msg[0] if msg else repr(err))
        print(f"error: {text.strip()}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
