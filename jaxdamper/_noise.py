r"""White-noise excitation of an impacting damper: the stationary mean square of $x_1$ by an
ensemble of trajectories, with its sampling error.

The force is `WhiteNoise(S0)`: two-sided spectral density $S_0$, autocorrelation
$2\pi S_0\,\delta(\tau)$. Each ensemble member is one realisation, a `SampledForce` of
independent normal samples of variance $2\pi S_0/\Delta t$ at spacing $\Delta t$, linear in
between, simulated on the hybrid route (the samples are its step ends) in windows of
`window` samples chained end to end. A member starts in the bare structure's stationary
distribution ($x_1 \sim N(0, \pi S_0/(kc))$, $\dot x_1 \sim N(0, \omega^2\pi S_0/(kc))$, the
impact mass at a uniform place in the clearance moving with the structure), runs `burn_in`
seconds to forget it, then `horizon` seconds over which $\int x_1^2\,dt$ is accumulated
exactly (the route's own integral). The members are independent, so the estimate is their
mean and its standard error their standard deviation over $\sqrt{K}$.

What is approximated, and by how much:
- **Sampling** (the standard error, `stderr`): for a lightly damped structure the relative
  error of one member's mean square is about $\sqrt{2/(\zeta_e\omega T)}$ with $\zeta_e$ the
  effective damping and $T$ the horizon, so `stderr` falls as $1/\sqrt{KT}$.
- **Band limit** (`spectral_bias`): the interpolated noise has the spectral density
  $S_0\,\mathrm{sinc}^4(\omega\Delta t/2)$, flat to $-(\omega\Delta t)^2/6$ relative at the
  structure's frequency: -0.64 % at the default $\Delta t = T_1/32$ ($T_1 = 2\pi/\omega$),
  for the response at that frequency; content near the contact frequency is filtered more.
- **Burn-in**: the start's excess decays like $e^{-2\zeta_e\omega t}$; the default burn-in,
  $3/(\zeta\omega)$ with the bare structure's $\zeta$, leaves at most $e^{-6} = 0.25\,\%$ of it.
- **The trajectories** are as accurate as the hybrid route's tolerances (1e-8 by default),
  far below the sampling error.

**No gradient.** For fixed realisations (the same `key`) the estimate is a function of the
parameters, but not a smooth one: a random trajectory's sensitivity grows through its impacts.
Measured by `python experiments/h2_gradient.py` (d = 0.04 m, 4 members of 40 s): central
differences of the estimate in d give 461 at a step of 1e-4 m and -3161 at 1e-6 m, and reverse
mode through one member's 48 s trajectory gives -8.1e17 m^2/m against a mean square of 8.0e-5
m^2. `h2_variance` of an impacting damper therefore refuses differentiation; a design scans
`h2_estimate` over the parameter with a common key.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._contact import Restitution
from ._routes.hybrid import Hybrid
from ._scene import SDOF, InitialState, SampledForce, Scene, WhiteNoise


@dataclasses.dataclass(frozen=True)
class H2Estimate:
    """An ensemble estimate of the white-noise mean square of x1 (`h2_estimate`).

    - `value`: $\\overline{x_1^2}\\,k^2/(\\pi S_0\\omega)$, the normalisation of `h2_variance`
      (1/(2 zeta) for the bare structure); `stderr` its standard error.
    - `mean_square`: $\\overline{x_1^2}$ in m^2, `members` K, `horizon` and `burn_in` in s per
      member, `dt` the force's sample spacing in s, `spectral_bias` the band limit's leading
      relative bias at the structure's frequency, `impacts_per_second` the contacts counted over
      the horizons, `member_values` each member's `value`.
    """

    value: float
    stderr: float
    mean_square: float
    members: int
    horizon: float
    burn_in: float
    dt: float
    spectral_bias: float
    impacts_per_second: float
    member_values: tuple

    def as_dict(self):
        out = dataclasses.asdict(self)
        out["member_values"] = list(self.member_values)
        return out


@dataclasses.dataclass(frozen=True)
class _Plan:
    """The static shape of an ensemble: sample spacing, window and window counts."""

    dt: float
    window: int  # samples per window
    n_burn: int  # windows of burn-in
    n_meas: int  # windows measured
    members: int

    @property
    def horizon(self):
        return self.n_meas * self.window * self.dt

    @property
    def burn_in(self):
        return self.n_burn * self.window * self.dt


def _plan(scene, members, horizon, burn_in, dt, window) -> _Plan:
    st = scene.structure
    if not isinstance(st, SDOF):
        raise NotImplementedError(f"h2_estimate handles an SDOF structure; this scene's is {st.label}.")
    if not isinstance(scene.forcing, WhiteNoise):
        raise ValueError(
            "Argument `scene` must have a WhiteNoise forcing (scene file: forcing kind "
            f"\"white-noise\" with S0), but has {type(scene.forcing).__name__}: the mean square of "
            "an impacting damper depends on the noise level, not only on its shape."
        )
    w = float(st.omega)
    period = 2 * math.pi / w
    dt = period / 32 if dt is None else float(dt)
    if not dt > 0:
        raise ValueError(f"Argument `dt` (in s) must be > 0, but is {dt}.")
    window = 256 if window is None else int(window)
    if window < 2:
        raise ValueError(f"Argument `window` must be >= 2 samples, but is {window}.")
    members = int(members)
    if members < 2:
        raise ValueError(f"Argument `members` must be >= 2 (a standard error needs two), but is {members}.")
    span = window * dt
    zeta = float(st.zeta)
    if burn_in is None:
        burn_in = 3.0 / (zeta * w) if zeta > 0 else 50 * period
    if not float(burn_in) >= 0:
        raise ValueError(f"Argument `burn_in` (in s) must be >= 0, but is {burn_in}.")
    horizon = 100 * period if horizon is None else float(horizon)
    if not horizon > 0:
        raise ValueError(f"Argument `horizon` (in s) must be > 0, but is {horizon}.")
    return _Plan(dt, window, int(math.ceil(float(burn_in) / span)), max(1, int(round(horizon / span))), members)


@eqx.filter_jit
def _ensemble(route, scene, keys, plan: _Plan):
    """Per member: the mean square of x1 over the measured windows and the contacts counted."""
    st, dm = scene.structure, scene.damper
    S0 = scene.forcing.S0
    k, c = st.k, st.c
    sx = jnp.sqrt(jnp.pi * S0 / jnp.where(c > 0, k * c, jnp.inf))  # 0 for an undamped structure
    sigma = jnp.sqrt(2.0 * jnp.pi * S0 / plan.dt)
    span = plan.window * plan.dt
    ts = jnp.array([span])
    n_win = plan.n_burn + plan.n_meas
    edge = 0.45 if isinstance(dm.contact, Restitution) else 0.5

    def member(key):
        kx, kv, ky, kf = jax.random.split(key, 4)
        x1 = sx * jax.random.normal(kx, dtype=jnp.float64)
        v1 = st.omega * sx * jax.random.normal(kv, dtype=jnp.float64)
        y = dm.d * jax.random.uniform(ky, minval=-edge, maxval=edge, dtype=jnp.float64)
        f0 = sigma * jax.random.normal(jax.random.fold_in(kf, n_win), dtype=jnp.float64)

        def window(carry, j):
            z, last = carry
            new = sigma * jax.random.normal(jax.random.fold_in(kf, j), (plan.window,), dtype=jnp.float64)
            force = SampledForce(jnp.concatenate([last[None], new]), plan.dt)
            s = Scene(st, dm, InitialState(z[0], z[1], z[2], z[3]), span, force)
            tr = route.run(s, ts)
            z = jnp.stack([tr.x1[-1], tr.v1[-1], tr.x2[-1], tr.v2[-1]])
            measured = j >= plan.n_burn
            return (z, new[-1]), (jnp.where(measured, tr.int_x1_sq, 0.0),
                                  jnp.where(measured, tr.impacts.count, 0))

        z0 = jnp.stack([x1, v1, x1 + y, v1])
        _, (sq, ev) = jax.lax.scan(window, (z0, f0), jnp.arange(n_win))
        return jnp.sum(sq) / plan.horizon, jnp.sum(ev)

    return jax.vmap(member)(keys)


def _keys(key, members):
    key = jax.random.PRNGKey(key) if isinstance(key, int) else key
    return jax.random.split(key, members)


def _normalisation(scene):
    st = scene.structure
    return st.k**2 / (jnp.pi * scene.forcing.S0 * st.omega)


def _route(route, scene):
    route = Hybrid() if route is None else route
    if not isinstance(route, Hybrid):
        raise ValueError(
            f"Argument `route` must be a Hybrid route (a sampled force is not piecewise linear "
            f"in the exact route's sense), but is {type(route).__name__}."
        )
    reason = route.supports(scene)
    if reason is not None:
        raise NotImplementedError(f"h2_estimate: {reason} (h2_variance is exact there).")
    return route


_NO_GRADIENT = (
    "h2_variance of an impacting damper is an ensemble estimate and has no usable gradient (a "
    "random trajectory's sensitivity grows through its impacts; see jaxdamper._noise): scan "
    "jd.h2_estimate over the parameter with a common key instead."
)


@jax.custom_jvp
def _estimate_only(x):
    return x


@_estimate_only.defjvp
def _estimate_only_jvp(primals, tangents):
    raise ValueError(_NO_GRADIENT)


def h2_members(scene, *, members=16, horizon=None, burn_in=None, dt=None, window=None, key=0, route=None):
    """Each member's normalised mean square (the arguments as for `h2_estimate`); refuses
    differentiation (module docstring)."""
    plan = _plan(scene, members, horizon, burn_in, dt, window)
    route = _route(route, scene)
    # refuse a derivative before tracing one through the ensemble
    scene = jax.tree.map(lambda x: _estimate_only(x) if eqx.is_inexact_array(x) else x, scene)
    sq, _ = _ensemble(route, scene, _keys(key, plan.members), plan)
    return sq * _normalisation(scene)


def h2_estimate(scene, *, members=16, horizon=None, burn_in=None, dt=None, window=None, key=0,
                route=None) -> H2Estimate:
    r"""The stationary mean square of $x_1$ under the scene's `WhiteNoise` force, by an ensemble
    of trajectories on the hybrid route, normalised as `h2_variance` ($\sigma^2k^2/(\pi S_0\omega)$),
    with its standard error (module docstring: what is approximated and by how much).

    **Arguments:**
    - `scene`: an SDOF scene whose `forcing` is `WhiteNoise(S0)` (its `initial` and `t1` are
      not used).
    - `members`: independent realisations K, >= 2 (default 16).
    - `horizon`: measured seconds per member (default 100 structural periods).
    - `burn_in`: seconds simulated first and not measured (default $3/(\zeta\omega)$).
    - `dt`: the force's sample spacing in s (default a 32nd of the structural period).
    - `window`: samples per hybrid-route solve (default 256); lower it if a window needs more
      than the route's `max_segments` contacts.
    - `key`: an int seed or a JAX PRNG key; the same key gives the same realisations.
    - `route`: a `Hybrid` route (default `Hybrid()`).

    Example:
        >>> import jaxdamper as jd
        >>> scene = jd.Scene(jd.SDOF(omega=6.283, zeta=0.1), jd.ImpactDamper(mu=0.05, d=10.0),
        ...                  jd.InitialState(), 1.0, jd.WhiteNoise(S0=1e-3))
        >>> est = jd.h2_estimate(scene, members=4, horizon=20.0, burn_in=5.0)
        >>> abs(est.value - 5.0) < 4 * est.stderr + 0.01 * 5.0   # the bare structure: 1/(2 zeta)
        True
    """
    plan = _plan(scene, members, horizon, burn_in, dt, window)
    route = _route(route, scene).prepare(scene)
    sq, ev = _ensemble(route, scene, _keys(key, plan.members), plan)
    norm = float(_normalisation(scene))
    sq = np.asarray(sq)
    if not np.all(np.isfinite(sq)):
        raise FloatingPointError(
            "h2_estimate: a member's mean square is not finite (a solve diverged): check the "
            "scene's parameters, or tighten the hybrid route's tolerances."
        )
    vals = sq * norm
    w = float(scene.structure.omega)
    return H2Estimate(
        value=float(np.mean(vals)),
        stderr=float(np.std(vals, ddof=1) / math.sqrt(plan.members)),
        mean_square=float(np.mean(sq)),
        members=plan.members,
        horizon=plan.horizon,
        burn_in=plan.burn_in,
        dt=plan.dt,
        spectral_bias=-((w * plan.dt) ** 2) / 6.0,
        impacts_per_second=float(np.sum(np.asarray(ev)) / (plan.members * plan.horizon)),
        member_values=tuple(float(v) for v in vals),
    )
