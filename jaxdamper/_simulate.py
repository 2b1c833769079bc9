"""`simulate`: pick the cheapest route that is exact for the scene, check inputs, run it."""

from __future__ import annotations


import equinox as eqx
import jax.numpy as jnp

from ._routes.base import AbstractRoute
from ._routes.exact import Exact
from ._scene import SDOF, Scene, WhiteNoise
from ._contact import unclamped
from ._validate import traced


def default_route(scene: Scene) -> AbstractRoute:
    """The exact route where the scene is piecewise linear, else the hybrid route."""
    if Exact().supports(scene) is None:
        return Exact()
    from ._routes.hybrid import Hybrid

    return Hybrid()


def _checked(scene: Scene) -> Scene:
    """Repeat the construction-time range checks (`_validate.RANGES`) for values that were traced
    under jit."""
    checks = [(lambda s, k=k: getattr(s.structure, k), k) for k in scene.structure.parameters]
    checks += [(lambda s, k=k: getattr(s.damper, k), k) for k in scene.damper.parameters]
    checks.append((lambda s: s.t1, "t1"))
    inner = unclamped(scene.damper.contact)
    for name in ("omega1", "zeta1", "alpha", "K", "chi"):
        if hasattr(inner, name):
            checks.append(((lambda nm: (lambda s: getattr(unclamped(s.damper.contact), nm)))(name), name))
    for path, name in checks:
        scene = eqx.tree_at(path, scene, traced(path(scene), name))
    return scene


@eqx.filter_jit
def _run(route, scene, ts):
    return route.run(_checked(scene), ts)


def simulate(scene: Scene, route: AbstractRoute | None = None, *, ts=None, n_save: int = 1001):
    """Simulate a scene over [0, t1].

    **Arguments:**
    - `scene`: the `Scene`.
    - `route`: `Exact(...)`, `Hybrid(...)` or `Smooth(...)`; by default the cheapest route that is
      exact for the scene (`Exact` for Kelvin-Voigt, clamped Kelvin-Voigt or restitution with
      free or harmonic forcing; `Hybrid` otherwise).
    - `ts`: save times (increasing, within [0, t1]); by default `n_save` evenly spaced times
      from 0 to t1 inclusive.
    - `n_save`: number of save times when `ts` is not given, >= 2.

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
    route = route.prepare(scene)  # outside jit, where the scene's values are concrete
    if ts is None:
        if int(n_save) < 2:
            raise ValueError(f"Argument `n_save` must be >= 2, but is {n_save}.")
        ts = jnp.linspace(0.0, 1.0, int(n_save)) * scene.t1
    else:
        ts = jnp.asarray(ts, dtype=jnp.float64)
        if ts.ndim != 1 or ts.shape[0] < 1:
            raise ValueError(f"Argument `ts` must be a 1-d array of save times, but has shape {ts.shape}.")
    return _run(route, scene, ts)
