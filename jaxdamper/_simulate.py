"""`simulate`: pick the cheapest route that is exact for the scene, check inputs, run it."""

from __future__ import annotations


import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._results import RESULTS

from ._routes.base import AbstractRoute
from ._routes.exact import Exact
from ._scene import SDOF, Scene, WhiteNoise
from ._contact import unclamped
from ._validate import RANGES, traced


_MAX_EVENTS = 65536  # the largest buffer simulate grows an Exact(max_events=None) route to


def default_route(scene: Scene) -> AbstractRoute:
    """The exact route where the scene is piecewise linear, else the hybrid route."""
    if Exact().supports(scene) is None:
        return Exact()
    from ._routes.hybrid import Hybrid

    return Hybrid()


_RANGED_PARTS = (  # the parts of a scene whose fields carry declared ranges
    lambda s: s.structure,
    lambda s: s.damper,
    lambda s: unclamped(s.damper.contact),
    lambda s: s.forcing,
)


def _checked(scene: Scene) -> Scene:
    """Repeat the construction-time range checks (`_validate.RANGES`) for values that were traced
    under jit: every array field of the structure, the damper, its contact law (inside a
    `Clamped`) and the forcing whose range has a bound, and t1. (Fields that must only be finite,
    such as the initial state, and the beam damper's x0 <= l, are checked at construction only.)"""
    checks = []
    for part in _RANGED_PARTS:
        module = part(scene)
        for field in dataclasses.fields(module):
            r = RANGES.get(field.name)
            value = getattr(module, field.name, None)
            if r is None or (r.lo is None and r.hi is None) or not eqx.is_inexact_array(value):
                continue
            checks.append(((lambda part, name: lambda s: getattr(part(s), name))(part, field.name), field.name))
    checks.append((lambda s: s.t1, "t1"))
    for path, name in checks:
        scene = eqx.tree_at(path, scene, traced(path(scene), name))
    return scene


@eqx.filter_jit
def _run(route, scene, ts):
    return route.run(_checked(scene), ts)


def simulate(scene: Scene, route: AbstractRoute | None = None, *, ts=None, n_save: int = 1001, throw=None):
    """Simulate a scene over [0, t1].

    **Arguments:**
    - `scene`: the `Scene`.
    - `route`: `Exact(...)`, `Hybrid(...)` or `Smooth(...)`; by default the cheapest route that is
      exact for the scene (`Exact` for Kelvin-Voigt, clamped Kelvin-Voigt or restitution with
      free or harmonic forcing; `Hybrid` otherwise).
    - `ts`: save times (increasing, within [0, t1]); by default `n_save` evenly spaced times
      from 0 to t1 inclusive.
    - `n_save`: number of save times when `ts` is not given, >= 2.
    - `throw`: whether a failed solve raises (True) or returns a trajectory whose `result` names
      the failure and whose values are NaN (False); None (default) keeps the route's own
      `throw` (True unless set). An `Exact` route whose `max_events` is None is grown and rerun
      here when a trajectory needs more switches (outside jit, where the failure is known).

    **Returns:** a `Trajectory`.

    Example:
        >>> import jaxdamper as jd
        >>> scene = jd.io.reference_scene()
        >>> traj = jd.simulate(scene, n_save=11)
        >>> int(traj.impacts.count) > 0
        True
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"Argument `scene` must be a Scene, but is {type(scene).__name__}.")
    if isinstance(scene.forcing, WhiteNoise):
        raise TypeError(
            "Argument `scene` has a WhiteNoise forcing, a random process: simulate one realisation "
            "(scene.forcing.realisation(key, n, dt), a SampledForce), or use jd.h2_estimate."
        )
    if route is None:
        route = default_route(scene)
    if not isinstance(route, AbstractRoute):
        raise TypeError(
            f"Argument `route` must be Exact, Hybrid or Smooth, but is {type(route).__name__}."
        )
    reason = route.supports(scene)
    if reason is not None:
        raise NotImplementedError(reason + ("; use route=Hybrid(...)." if isinstance(scene.structure, SDOF) else ""))
    if throw is not None:
        route = dataclasses.replace(route, throw=bool(throw))
    route = route.prepare(scene)  # outside jit, where the scene's values are concrete
    if ts is None:
        if int(n_save) < 2:
            raise ValueError(f"Argument `n_save` must be >= 2, but is {n_save}.")
        ts = jnp.linspace(0.0, 1.0, int(n_save)) * scene.t1
    else:
        ts = jnp.asarray(ts, dtype=jnp.float64)
        if ts.ndim != 1 or ts.shape[0] < 1:
            raise ValueError(f"Argument `ts` must be a 1-d array of save times, but has shape {ts.shape}.")
    traced_scene = any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(scene))
    if isinstance(route, Exact) and not (traced_scene or isinstance(ts, jax.core.Tracer)):
        # outside jit every output is returned, so no form is dropped: stack them (one program)
        route = dataclasses.replace(route, stack_forms=True)
    if not (isinstance(route, Exact) and route.max_events is None) or traced_scene:
        return _run(route, scene, ts)  # under jit the failure is not known here: one size
    # the event buffer sizes itself: grow it fourfold on overflow and rerun
    size = route.events
    while True:
        sized = dataclasses.replace(route, max_events=size)
        try:
            traj = _run(sized, scene, ts)
        except eqx.EquinoxRuntimeError as err:
            if "more than max_events=" in str(err) and size < _MAX_EVENTS:
                size = min(4 * size, _MAX_EVENTS)
                continue
            raise
        if (not route.throw and np.ndim(traj.result._value) == 0
                and bool(traj.result == RESULTS.max_events_reached) and size < _MAX_EVENTS):
            size = min(4 * size, _MAX_EVENTS)
            continue
        return traj
