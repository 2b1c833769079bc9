"""Gradients and gradient-based design on optax: parameters by name, objectives, bounds.

Parameters are named in the paper's notation and live in the `Scene`; `set_params` writes
values into a scene with `eqx.tree_at`, so the same scene object is what is differentiated.

    zeta1, omega1   contact damping ratio and frequency (Kelvin-Voigt, clamped or not)
    alpha           restitution coefficient (Restitution)
    mu, d           mass ratio, clearance
    zeta            structural damping ratio
    x10, v10, x20, v20   initial state (x20 is the paper's y0 when x10 = 0)
    F               harmonic forcing amplitude
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._contact import unclamped
from ._metrics import OBJECTIVES as _TRAJECTORY_OBJECTIVES
from ._metrics import _e0
from ._routes.exact import Exact, forms_read, levels_for_steps, member_steps
from ._scene import Harmonic, InitialState, Scene
from ._simulate import default_route, simulate


def _contact(s):
    return unclamped(s.damper.contact)


PARAMETERS: dict[str, Callable] = {
    "zeta1": lambda s: _contact(s).zeta1,
    "omega1": lambda s: _contact(s).omega1,
    "alpha": lambda s: _contact(s).alpha,
    "mu": lambda s: s.damper.mu,
    "d": lambda s: s.damper.d,
    "zeta": lambda s: s.structure.zeta,
    "x10": lambda s: s.initial.x1,
    "v10": lambda s: s.initial.v1,
    "x20": lambda s: s.initial.x2,
    "v20": lambda s: s.initial.v2,
    "F": lambda s: s.forcing.F,
    # beam scenes
    "x0": lambda s: s.damper.x0,
    "m": lambda s: s.damper.m,
    "P": lambda s: s.initial.P,
    "y0": lambda s: s.initial.y0,
}


def _path(name):
    if name not in PARAMETERS:
        raise ValueError(f"Unknown parameter `{name}`; known: {', '.join(PARAMETERS)}.")
    return PARAMETERS[name]


def get_params(scene, names) -> dict:
    """The named parameters of a scene, as a dict of scalar arrays."""
    out = {}
    for n in names:
        try:
            out[n] = _path(n)(scene)
        except AttributeError as err:
            raise ValueError(f"Parameter `{n}` does not exist in this scene ({err}).") from err
    return out


def set_params(scene, values: dict):
    """A copy of `scene` with the named parameters replaced (traceable; no range checks here,
    `simulate` repeats them under jit)."""
    for n, v in values.items():
        path = _path(n)
        scene = eqx.tree_at(path, scene, jnp.asarray(v, dtype=jnp.float64))
    return scene


def late_energy(scene, route=None):
    r"""The `slow-mode` objective: mean of $E/E_0$ over the last half of the horizon,
    $\frac{2}{t_1}\int_{t_1/2}^{t_1} E\,dt / E_0$.

    Late in a free decay the slowest-decaying mode dominates, so this is what the paper's
    optima (Eqs. 22-23, which cancel the slow mode) minimise at leading order. The window is
    integrated by restarting the simulation from the state at $t_1/2$ (harmonic forcing keeps
    its phase), not as a difference of running integrals from 0, which would cancel
    catastrophically once the late energy falls below ~1e-16 of the early energy. The restart
    costs a second simulation and loses any contact in progress at t1/2 only in its booking,
    not in the dynamics (the regime follows from the state). On the exact route both
    simulations integrate the energy alone (`Exact.forms`), the same route for both, so that
    the second reuses the first's trace."""
    route = _for_metric(scene, route, lambda traj: traj.int_energy)
    half = 0.5 * scene.t1
    first = simulate(Scene(scene.structure, scene.damper, scene.initial, half, scene.forcing), route, n_save=2)
    e0 = _e0(first)
    init = InitialState(first.x1[-1], first.v1[-1], first.x2[-1], first.v2[-1])
    forcing = scene.forcing
    if isinstance(forcing, Harmonic):
        forcing = Harmonic(forcing.F, forcing.Omega, forcing.phase + forcing.Omega * half)
    second = simulate(Scene(scene.structure, scene.damper, init, half, forcing), route, n_save=2)
    return second.int_energy / half / e0


OBJECTIVES = {**_TRAJECTORY_OBJECTIVES, "slow-mode": None, "h2": None, "frf-peak": None}


def objective_fn(scene, objective="rms", route=None, *, throw=None):
    """`f(params: dict) -> scalar`: the objective of the scene with the named parameters set.

    `objective` is a name in `OBJECTIVES` (rms, energy-integral, final-energy over [0, t1];
    slow-mode = `late_energy`; h2 = `h2_variance`, the white-noise variance of the linear
    limit; an impacting damper's is `h2_estimate`, which has no gradient) or a function of a `Trajectory`. Integrals are exact on the exact
    route."""
    if isinstance(objective, str) and objective not in OBJECTIVES:
        raise ValueError(f"Unknown objective `{objective}`; known: {', '.join(OBJECTIVES)}.")
    if objective == "slow-mode":
        return lambda params: late_energy(set_params(scene, params), route)
    if objective == "h2":
        from ._design import _is_linear_limit, h2_variance

        if not _is_linear_limit(scene):
            raise ValueError(
                "The h2 objective of an impacting damper is an ensemble estimate with a sampling "
                "error and no usable gradient (a random trajectory's pathwise derivative through "
                "its impacts grows without bound): use jd.h2_estimate(scene) for its value and "
                "standard error, over a grid of the design parameter with a common key."
            )
        return lambda params: h2_variance(set_params(scene, params))
    if objective == "frf-peak":
        raise ValueError(
            "The frf-peak objective is a maximum over a continued frequency response, not a "
            "traceable function: use jd.frf_peak(scene, band, names) for its value and gradient "
            "and jd.minimise_peak(scene, params, band) to minimise it."
        )
    metric = OBJECTIVES[objective] if isinstance(objective, str) else objective
    route = _for_metric(scene, route, metric)

    def f(params):
        return metric(simulate(set_params(scene, params), route, n_save=2, throw=throw))

    def with_status(params):
        traj = simulate(set_params(scene, params), route, n_save=2, throw=False)
        return metric(traj), traj.result

    variants = {}

    def for_sweep(values):
        """This objective for a sweep over `values` (names -> 1-d arrays of the members'
        concrete values), with the exact route's table levels sized to reach [0, t1] in every
        member's fastest regime (`levels_for` over the members). Under the sweep's jit the
        parameters are traced and the levels cannot be read from them, so the route would
        compile its default of 6 where 4 may reach (scene 1: a value and gradient in (d,
        zeta1, x20) per member took 0.93 ms with 6, performance page, item 18). Returns this
        objective itself where the route is not exact, its levels are fixed, or the members'
        steps are not finite; one function per number of levels, so that a sweep's compiled
        program is reused."""
        exact = route if route is not None else default_route(scene)
        if not isinstance(exact, Exact) or exact.levels is not None:
            return f
        members = jax.vmap(lambda p: set_params(scene, p))({k: jnp.asarray(v) for k, v in values.items()})
        levels = levels_for_steps(np.max(np.asarray(member_steps(members))))
        if levels is None:
            return f
        if levels not in variants:
            variants[levels] = objective_fn(scene, objective, dataclasses.replace(exact, levels=levels), throw=throw)
        return variants[levels]

    f.with_status = with_status  # (value, Trajectory.result), never raising: what jd.sweep(throw=False) uses
    f.for_sweep = for_sweep  # what jd.sweep calls with its members' values
    f.route = route  # the route it simulates with (None: the scene's default)
    return f


def _for_metric(scene, route, metric):
    """The exact route (given, or the default for the scene) integrating only the quadratic
    forms `metric` reads (`Exact.forms`, `forms_read`): the rms objective traces the replay's
    x1^2 integral alone, where dead-code elimination would drop the other five only after
    tracing them (performance page, item 12). Another route, or forms already set: `route`."""
    exact = route if route is not None else default_route(scene)
    if not isinstance(exact, Exact) or exact.forms is not None:
        return route
    forms = forms_read(metric)
    return route if forms is None else dataclasses.replace(exact, forms=forms)


def sensitivity(scene, wrt, metric="rms", route=None):
    """Value and gradient of a metric with respect to the named parameters (reverse mode,
    switching times included). Returns (value, {name: derivative}).

    For a metric of a trajectory (a name in `jaxdamper._metrics.OBJECTIVES`, or a function) the
    scene is an argument of the compiled function, not a constant of it: a later call with a
    scene of the same kind, the same route, metric and names (another design, another horizon)
    reuses the compilation. The route is prepared for the scene here, where its values are
    concrete (`Exact.prepare`: the tables' levels; the linear form where d = 0 and d is not
    differentiated)."""
    p0 = get_params(scene, wrt)
    if isinstance(metric, str) and metric not in _TRAJECTORY_OBJECTIVES:  # scene-level objectives
        return eqx.filter_jit(jax.value_and_grad(objective_fn(scene, metric, route)))(p0)
    if route is None:
        route = default_route(scene)
    if isinstance(route, Exact):
        prepared = route.prepare(scene)
        # a differentiated d keeps the switching machinery (the linear form has no d)
        route = dataclasses.replace(prepared, linear=route.linear) if "d" in p0 else prepared
    return _sensitivity_jit(scene, p0, metric, route)


@eqx.filter_jit
def _sensitivity_jit(scene, p0, metric, route):
    """`sensitivity`'s compiled work: the scene, and the parameters' values, are arguments."""
    return jax.value_and_grad(objective_fn(scene, metric, route))(p0)


# ---------------------------------------------------------------- bounds by reparametrisation
def _to_unconstrained(p, lo, hi):
    if lo is not None and hi is not None:
        r = (p - lo) / (hi - lo)
        return jnp.log(r) - jnp.log1p(-r)
    if lo is not None:
        return p - lo + jnp.log(-jnp.expm1(-(p - lo)))  # inverse softplus
    if hi is not None:
        return -(hi - p + jnp.log(-jnp.expm1(-(hi - p))))
    return p


def _to_constrained(u, lo, hi):
    if lo is not None and hi is not None:
        return lo + (hi - lo) * jax.nn.sigmoid(u)
    if lo is not None:
        return lo + jax.nn.softplus(u)
    if hi is not None:
        return hi - jax.nn.softplus(-u)
    return u


@dataclasses.dataclass
class OptimiseResult:
    """What `optimise` returns: the optimum by name, the objective at start and end, the number
    of steps, why it stopped, and the history (one dict per step: step, value, params)."""

    optimum: dict
    value_start: float
    value_end: float
    steps: int
    converged: bool
    reason: str
    history: list
    gradient_check: "GradientCheck | None" = None


class RoughGradientWarning(UserWarning):
    """The objective's AD gradient disagrees with its finite differences at the start point:
    over many impacts the objective is rough and its exact derivative describes only the local
    wiggle (see `check_gradient`, `smoothed_objective`)."""


def start_bounds(params: dict, bounds: dict) -> dict:
    """{name: (lo, hi)} for every parameter (None for an open side), refusing a start value that
    does not lie strictly inside its bounds (the reparametrisation needs an interior start)."""
    lims = {n: bounds.get(n, (None, None)) for n in params}
    for n, (lo, hi) in lims.items():
        v = float(params[n])
        if (lo is not None and not v > lo) or (hi is not None and not v < hi):
            raise ValueError(f"Start value of `{n}` ({v}) must lie strictly inside its bounds {lims[n]}.")
    return lims


def optimise(
    fn,
    params: dict,
    *,
    optimiser: optax.GradientTransformationExtraArgs | None = None,
    bounds: dict | None = None,
    max_steps: int = 100,
    gtol: float = 1e-12,
    xtol: float = 1e-11,
    ftol: float = 0.0,
    progress: Callable | None = None,
    on_rough: str = "warn",
) -> OptimiseResult:
    """Minimise `fn(params)` over a dict of scalar parameters with an optax optimiser.

    **Arguments:**
    - `fn`: objective, a differentiable function of the dict (e.g. from `objective_fn`).
    - `params`: starting values.
    - `optimiser`: any optax transformation (default `optax.lbfgs()`, which line-searches and
      suits these smooth low-dimensional problems; `optax.adam(lr)` works too).
    - `bounds`: `{name: (lo, hi)}` with `None` for an open side; enforced by reparametrisation
      (sigmoid for two sides, softplus for one), so the optimiser never leaves them.
    - `max_steps`, `gtol` (gradient norm in the unconstrained variables), `xtol` (step length
      relative to the variables), `ftol` (relative change of the objective; off by default, as
      objectives whose minimum is near zero change by large fractions to the end): the
      stopping rule.
    - `progress`: called as `progress(step, value)` after each step (the CLI shows it; the core
      never prints).
    - `on_rough`: before the first step the AD gradient is compared with finite differences at
      two scales (`check_gradient`, four evaluations per parameter). If they disagree the
      objective is too rough for a gradient method (a long horizon over many impacts):
      `"warn"` (default) issues a `RoughGradientWarning` and goes on, `"raise"` raises it as an
      error, `"ignore"` skips the check. Objectives from `smoothed_objective` are not checked:
      their gradient is Stein's, the derivative of the smoothed function, which finite
      differences of the quadrature do not reproduce on small steps. The check's result is
      `OptimiseResult.gradient_check`.
    """
    if on_rough not in ("warn", "raise", "ignore"):
        raise ValueError(f"`on_rough` must be 'warn', 'raise' or 'ignore', but is {on_rough!r}")
    bounds = bounds or {}
    names = list(params)
    lims = start_bounds(params, bounds)
    u0 = {n: _to_unconstrained(jnp.asarray(params[n], jnp.float64), *lims[n]) for n in names}
    # one compiled value-and-gradient of `fn` serves the roughness check, the line search's
    # start and the final value (each a separate compilation before: measured on scene 1's RMS
    # over 2 periods, optimise with 8 L-BFGS steps took 47 s before and 33 s after the first two)
    vg_fn = _compiled_value_and_grad(fn)
    chk = None
    if on_rough != "ignore" and not getattr(fn, "_jd_smoothed", False):
        chk = _check_gradient(vg_fn, {n: float(params[n]) for n in names})
        if not chk.informative:
            msg = (f"The gradient of the objective is not informative at the start point: AD {chk.ad} "
                   f"against finite differences {chk.fd_coarse} (relative step 1e-3) and {chk.fd_fine} (1e-4), "
                   f"disagreement {chk.worst:.2g}. The objective is rough on scales below any useful step "
                   "(typically a horizon over many impacts). Shorten the horizon, or optimise "
                   "jd.smoothed_objective(fn, sigma) with optax.adam; on_rough='ignore' silences this.")
            if on_rough == "raise":
                raise RoughGradientWarning(msg)
            warnings.warn(msg, RoughGradientWarning, stacklevel=2)

    # the step evaluates the objective through `vg_fn`, already compiled, by a host callback
    # (`_compiled_objective`): the zoom line search differentiates its `value_fn` in two
    # branches, so a traced objective compiled the route's gradient twice more inside the step
    # (scene 1's RMS over 1 period, optimise with 5 L-BFGS steps: 28.7 s before, 8.2 s after)
    fn_c = _compiled_objective(vg_fn)

    def f_u(u):
        return fn_c({n: _to_constrained(u[n], *lims[n]) for n in names})

    opt = optax.lbfgs() if optimiser is None else optimiser
    u, state = u0, opt.init(u0)
    # line-search optimisers (L-BFGS) keep the value and gradient at the accepted point in their
    # state: the step reads them there, and they are filled in from `vg_fn` where the state has
    # none (the start)
    line_search = bool(optax.tree.get_all_with_path(state, "value"))
    _vg = jax.value_and_grad(f_u)

    def fill(u, state):
        value, g_u = jax.jit(_vg)(u)
        return optax.tree.set(state, value=value, grad=g_u)

    @eqx.filter_jit
    def step(u, state):
        if line_search:
            value, grad = optax.tree.get(state, "value"), optax.tree.get(state, "grad")
        else:
            value, grad = _vg(u)
        updates, state = opt.update(grad, state, u, value=value, grad=grad, value_fn=f_u)
        u = optax.apply_updates(u, updates)
        gnorm = optax.tree.norm(grad)
        return u, state, value, gnorm

    history = []
    start = None
    reason, converged = f"max_steps={max_steps} reached", False
    prev = None
    for k in range(max_steps):
        if line_search and not math.isfinite(float(optax.tree.get(state, "value"))):
            state = fill(u, state)
        u_new, state, value, gnorm = step(u, state)
        value = float(value)
        if not math.isfinite(value):
            raise FloatingPointError(
                f"The objective is {value} at step {k} (parameters "
                f"{ {n: float(_to_constrained(u[n], *lims[n])) for n in names} }); tighten bounds or "
                "shorten the horizon."
            )
        if start is None:
            start = value
        history.append({"step": k, "value": value,
                        "params": {n: float(_to_constrained(u[n], *lims[n])) for n in names}})
        if progress is not None:
            progress(k, value)
        du = optax.tree.norm(jax.tree.map(lambda a, b: a - b, u_new, u))
        scale = optax.tree.norm(u)
        u = u_new
        if float(gnorm) <= gtol:
            reason, converged = f"gradient norm {float(gnorm):.1e} <= gtol={gtol}", True
            break
        if float(du) <= xtol * (float(scale) + xtol):
            reason, converged = f"step {float(du):.1e} <= xtol (relative)", True
            break
        if ftol > 0 and prev is not None and abs(prev - value) <= ftol * abs(value):
            reason, converged = f"relative change <= ftol={ftol}", True
            break
        prev = value
    optimum = {n: float(_to_constrained(u[n], *lims[n])) for n in names}
    end = float(optax.tree.get(state, "value")) if line_search else math.nan
    if not math.isfinite(end):  # (a line-search state holds the value at u, the optimum)
        end = float(vg_fn(optimum)[0])
    return OptimiseResult(optimum, start, end, len(history), converged, reason, history, chk)


def _compiled_objective(vg_fn):
    """`fn` as a traceable function whose value and gradient come from `vg_fn` (a compiled
    `jax.value_and_grad(fn)`) by a host callback: reverse-mode differentiable (a custom VJP that
    returns the gradient computed with the value), one call per evaluation, nothing of `fn`
    compiled again where it is traced."""

    def host(p):
        # a callback runs with the default device set and hands over arrays committed to it: a
        # tracing context and an argument sharding other than the caller's, for which `vg_fn`
        # would compile anew; unset the one and pass host arrays for the other
        with jax.default_device(None):
            value, g = vg_fn(jax.tree.map(np.asarray, p))
        return np.asarray(value, np.float64), jax.tree.map(lambda x: np.asarray(x, np.float64), g)

    def call(p):
        shapes = (jax.ShapeDtypeStruct((), jnp.float64),
                  jax.tree.map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.float64), p))
        return jax.pure_callback(host, shapes, p)

    @jax.custom_vjp
    def f(p):
        return call(p)[0]

    def bwd(g, ct):
        return (jax.tree.map(lambda x: ct * x, g),)

    f.defvjp(call, bwd)  # forward: (value, gradient), the gradient kept as the residual
    return f


# ---------------------------------------------------------------- long horizons
@dataclasses.dataclass
class GradientCheck:
    """AD gradient against central differences at two step sizes (see `check_gradient`)."""

    ad: dict
    fd_coarse: dict
    fd_fine: dict
    informative: bool
    worst: float


def check_gradient(fn, params: dict, rel_steps=(1e-3, 1e-4), rtol=0.05) -> GradientCheck:
    """Is the gradient of `fn` at `params` informative for an optimiser?

    Over many impacts an objective becomes a rough function of the parameters (the impact
    sequence rearranges on scales far below any step an optimiser takes): its exact derivative
    then describes only the local wiggle. This compares the AD gradient with central differences
    at two relative steps; the gradient counts as informative when all three agree within `rtol`
    (relative to their largest magnitude). `worst` is the largest relative disagreement."""
    return _check_gradient(_compiled_value_and_grad(fn), params, rel_steps, rtol)


def _compiled_value_and_grad(fn):
    """`jax.jit(jax.value_and_grad(fn))`, one per `fn`, so that `check_gradient(fn, p)` then
    `optimise(fn, p)` compile the objective's gradient once. It is kept as an attribute of `fn`
    (a reference cycle the garbage collector frees with `fn`; a dictionary keyed weakly by `fn`
    would hold its values' references to `fn` alive); a callable that takes no attributes gets a
    fresh one each time."""
    vg = getattr(fn, "_jd_value_and_grad", None)
    if vg is None:
        vg = jax.jit(jax.value_and_grad(fn))
        try:
            fn._jd_value_and_grad = vg
        except (AttributeError, TypeError):
            pass
    return vg


def _check_gradient(vg, params, rel_steps=(1e-3, 1e-4), rtol=0.05):
    """`check_gradient` with `vg`, a compiled value-and-gradient of the objective: one function
    for the gradient and the differences' values (a separate jit of the objective for the values
    cost a second compilation, about 4 s on the exact route, for 4 calls per parameter of a few
    ms each)."""

    def at(p):
        return vg({k: jnp.asarray(v, jnp.float64) for k, v in p.items()})

    g = at(params)[1]
    fds = []
    for rel in rel_steps:
        fd = {}
        for k, v in params.items():
            v = float(v)
            h = rel * (abs(v) if v != 0 else 1.0)
            fd[k] = (float(at({**params, k: v + h})[0]) - float(at({**params, k: v - h})[0])) / (2 * h)
        fds.append(fd)
    worst = 0.0
    for k in params:
        vals = [float(g[k]), fds[0][k], fds[1][k]]
        scale = max(abs(x) for x in vals) or 1.0
        worst = max(worst, (max(vals) - min(vals)) / scale)
    return GradientCheck({k: float(v) for k, v in g.items()}, fds[0], fds[1], worst <= rtol, worst)


def ensemble_objective(scene, objective="rms", route=None, *, vary="v10", spread=0.05, n=16):
    """The objective averaged over an ensemble of initial conditions: `vary` (a parameter name,
    by default the initial velocity) spread uniformly over +-`spread` relative around its value,
    one vmap. It smooths the *values* of a rough long-horizon objective (a design that works for
    a range of excitations), but its AD gradient is the mean of exact derivatives, which keeps
    their spikes (measured in experiments/clearance.py): wrap it in `smoothed_objective` to
    optimise it."""
    base = float(get_params(scene, [vary])[vary])
    offsets = jnp.linspace(-spread, spread, n) * (abs(base) if base != 0 else 1.0)
    inner = objective_fn(scene, objective, route)

    def f(params):
        return jnp.mean(jax.vmap(lambda dv: inner({**params, vary: base + dv}))(offsets))

    return f


def smoothed_objective(fn, sigma: dict, order: int = 8, relative: bool = False):
    r"""Remedy for rough objectives: $f_\sigma(\theta) = E[f(\theta + \sigma\odot\xi)]$,
    $\xi \sim N(0, I)$, over the parameters named in `sigma` (absolute widths), by a product
    Gauss-Hermite rule of `order` nodes per parameter (one vmap), and its gradient by Stein's
    identity, $\nabla f_\sigma = E[f(\theta + \sigma\odot\xi)\,\xi]/\sigma$.

    With `relative=True` the smoothing is multiplicative (log-normal), $\theta e^{\sigma\xi}$:
    `sigma` is then a relative width, the nodes never change the sign of a positive parameter
    (a clearance), and the width follows the parameter, which suits objectives that are rough
    on a scale proportional to it (the clearance study). The gradient is Stein's in
    $\log\theta$, divided by $\theta$.

    The gradient uses values only. The exact derivative of a rough function is a sum of spikes
    (the impact sequence rearranging), and averaging such derivatives over an ensemble keeps the
    spikes (measured in experiments/clearance.py); Stein's form is the derivative of the
    smoothed function itself, on the scale sigma that an optimiser can use. Cost: order^k
    evaluations for k smoothed parameters."""
    import numpy as np

    names = list(sigma)
    x, w = np.polynomial.hermite_e.hermegauss(order)  # probabilists' Hermite: weight e^{-x^2/2}
    w = w / w.sum()
    grids = np.meshgrid(*([x] * len(names)), indexing="ij")
    nodes = jnp.asarray(np.stack([g.ravel() for g in grids], axis=1))  # (order^k, k)
    weights = jnp.asarray(np.prod(np.meshgrid(*([w] * len(names)), indexing="ij"), axis=0).ravel())
    sig = jnp.asarray([float(sigma[n]) for n in names])

    def values(params):
        def at(node):
            shifted = dict(params)
            for i, n in enumerate(names):
                shifted[n] = params[n] * jnp.exp(sig[i] * node[i]) if relative else params[n] + sig[i] * node[i]
            return fn(shifted)

        return jax.vmap(at)(nodes)

    @jax.custom_jvp
    def f(params):
        return jnp.sum(weights * values(params))

    @f.defjvp
    def f_jvp(primals, tangents):
        (params,), (dparams,) = primals, tangents
        vals = jax.lax.stop_gradient(values(params))
        value = jnp.sum(weights * vals)
        grad = {n: jnp.sum(weights * vals * nodes[:, i]) / (sig[i] * (params[n] if relative else 1.0))
                for i, n in enumerate(names)}
        # parameters that are not smoothed keep their exact derivative
        others = {k: v for k, v in params.items() if k not in names}
        if others:
            _, d_other = jax.jvp(lambda o: jnp.sum(weights * values({**params, **o})), (others,),
                                 ({k: dparams[k] for k in others},))
        else:
            d_other = 0.0
        return value, sum(grad[n] * dparams[n] for n in names) + d_other

    def smoothed(params):
        return f(params)

    smoothed._jd_smoothed = True  # `optimise` skips its finite-difference check (see there)
    return smoothed
