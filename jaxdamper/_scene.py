r"""What is simulated: the structure, the damper, the forcing, the initial state and the horizon.

Notation is the paper's (Section 2, Fig. 1): main mass $M$ with $\omega = \sqrt{k/M}$ and
$\zeta = c/(2M\omega)$; impact mass $m = \mu M$ in a clearance $d$; $y = x_2 - x_1$. The float
fields are the differentiable parameters; structural choices are static.
"""

from __future__ import annotations

import abc
from collections.abc import Callable

import equinox as eqx
import jax.numpy as jnp

from ._contact import AbstractContactLaw, KelvinVoigt
from ._validate import as_float, check_range


class SDOF(eqx.Module):
    r"""Single-degree-of-freedom structure $M\ddot x_1 + c\dot x_1 + kx_1 = F(t) + F_c$.

    **Arguments:**
    - `M`: main mass in kg, > 0.
    - `omega`: natural frequency $\sqrt{k/M}$ in rad/s, > 0.
    - `zeta`: damping ratio $c/(2M\omega)$, in [0, 1).
    """

    M: jnp.ndarray
    omega: jnp.ndarray
    zeta: jnp.ndarray

    def __init__(self, M=1.0, omega=2 * jnp.pi, zeta=0.0):
        self.M = as_float("M", M)
        self.omega = as_float("omega", omega)
        self.zeta = as_float("zeta", zeta)

    def __check_init__(self):
        check_range("M", self.M, lo=0.0, lo_open=True, unit=" kg")
        check_range("omega", self.omega, lo=0.0, lo_open=True, unit=" rad/s")
        check_range("zeta", self.zeta, lo=0.0, hi=1.0, hi_open=True)

    @property
    def k(self):
        return self.M * self.omega**2

    @property
    def c(self):
        return 2.0 * self.M * self.zeta * self.omega


class ImpactDamper(eqx.Module):
    r"""An impact mass $m = \mu M$ moving freely in a clearance $d$ between two walls.

    Free flight while $|y| \le d/2$ (Eq. 2); contact with the right wall when $y > d/2$ and the
    left wall when $y < -d/2$, the contact law acting on the penetration $\delta = |y| - d/2$
    (Eq. 1 as printed omits the $d/2$ offset).

    **Arguments:**
    - `mu`: mass ratio $m/M$, > 0. Values >= 1 are allowed (the simulator does not need the
      small-mass assumption; only the closed forms of `jaxdamper.analytic` do).
    - `d`: clearance in m, >= 0 (`d = 0` is the linear tuned system of Eqs. 5-6).
    - `contact`: an `AbstractContactLaw`, by default the paper's `KelvinVoigt`.
    """

    mu: jnp.ndarray
    d: jnp.ndarray
    contact: AbstractContactLaw

    def __init__(self, mu, d, contact=None):
        self.mu = as_float("mu", mu)
        self.d = as_float("d", d)
        self.contact = KelvinVoigt(omega1=2 * jnp.pi, zeta1=0.0) if contact is None else contact

    def __check_init__(self):
        check_range("mu", self.mu, lo=0.0, lo_open=True)
        check_range("d", self.d, lo=0.0, unit=" m")
        if not isinstance(self.contact, AbstractContactLaw):
            raise TypeError(
                "Argument `contact` must be a contact law (KelvinVoigt, Clamped, HuntCrossley, "
                f"Restitution), but is {type(self.contact).__name__}."
            )


class AbstractForcing(eqx.Module):
    """An external force on the main mass, a function of time."""

    @abc.abstractmethod
    def __call__(self, t):
        """The force in N at time `t`."""


class NoForcing(AbstractForcing):
    """Free vibration (the paper's case)."""

    def __call__(self, t):
        return jnp.zeros_like(jnp.asarray(t, dtype=jnp.float64))


class Harmonic(AbstractForcing):
    r"""$F(t) = F_0\cos(\Omega t + \phi)$.

    Piecewise linear like the rest of the model (two extra linear states), so the exact route
    handles it.

    **Arguments:**
    - `F`: amplitude in N (any sign).
    - `Omega`: angular frequency in rad/s, > 0.
    - `phase`: phase in rad.
    """

    F: jnp.ndarray
    Omega: jnp.ndarray
    phase: jnp.ndarray

    def __init__(self, F, Omega, phase=0.0):
        self.F = as_float("F", F)
        self.Omega = as_float("Omega", Omega)
        self.phase = as_float("phase", phase)

    def __check_init__(self):
        check_range("F", self.F)
        check_range("Omega", self.Omega, lo=0.0, lo_open=True, unit=" rad/s")
        check_range("phase", self.phase)

    def __call__(self, t):
        return self.F * jnp.cos(self.Omega * t + self.phase)


class TimeFunction(AbstractForcing):
    """A user force `fn(t) -> N`, a JAX-traceable function. Hybrid and smooth routes only."""

    fn: Callable = eqx.field(static=True)

    def __call__(self, t):
        return jnp.asarray(self.fn(t), dtype=jnp.float64)


class InitialState(eqx.Module):
    r"""Positions (m) and velocities (m/s) of both masses at $t = 0$.

    With $x_1(0) = 0$, `x2` is the paper's $y_0$ (the impact mass's initial displacement
    $x_{20}$ of Eqs. 21-23).
    """

    x1: jnp.ndarray
    v1: jnp.ndarray
    x2: jnp.ndarray
    v2: jnp.ndarray

    def __init__(self, x1=0.0, v1=0.0, x2=0.0, v2=0.0):
        self.x1 = as_float("x1", x1)
        self.v1 = as_float("v1", v1)
        self.x2 = as_float("x2", x2)
        self.v2 = as_float("v2", v2)

    def __check_init__(self):
        for name in ("x1", "v1", "x2", "v2"):
            check_range(name, getattr(self, name))

    def as_array(self):
        return jnp.stack([self.x1, self.v1, self.x2, self.v2])


class Scene(eqx.Module):
    """Everything a simulation needs: structure, damper, forcing, initial state and horizon.

    **Arguments:**
    - `structure`: an `SDOF`.
    - `damper`: an `ImpactDamper`.
    - `initial`: an `InitialState`.
    - `t1`: horizon in s, > 0 (the simulation covers [0, t1]).
    - `forcing`: `NoForcing()` (default), `Harmonic(...)` or `TimeFunction(...)`.

    Example:
        >>> import jaxdamper as jd
        >>> scene = jd.Scene(
        ...     structure=jd.SDOF(M=1.0, omega=6.283185307179586, zeta=0.01),
        ...     damper=jd.ImpactDamper(mu=0.05, d=0.08, contact=jd.KelvinVoigt(314.16, 0.1)),
        ...     initial=jd.InitialState(v1=1.0, v2=1.0),
        ...     t1=5.0,
        ... )
    """

    structure: SDOF
    damper: ImpactDamper
    initial: InitialState
    t1: jnp.ndarray
    forcing: AbstractForcing

    def __init__(self, structure, damper, initial, t1, forcing=None):
        self.structure = structure
        self.damper = damper
        self.initial = initial
        self.t1 = as_float("t1", t1)
        self.forcing = NoForcing() if forcing is None else forcing

    def __check_init__(self):
        check_range("t1", self.t1, lo=0.0, lo_open=True, unit=" s")
        if not isinstance(self.structure, SDOF):
            raise TypeError(
                f"Argument `structure` must be an SDOF, but is {type(self.structure).__name__}."
            )
        if not isinstance(self.damper, ImpactDamper):
            raise TypeError(
                f"Argument `damper` must be an ImpactDamper, but is {type(self.damper).__name__}."
            )
        if not isinstance(self.initial, InitialState):
            raise TypeError(
                f"Argument `initial` must be an InitialState, but is {type(self.initial).__name__}."
            )
        if not isinstance(self.forcing, AbstractForcing):
            raise TypeError(
                "Argument `forcing` must be NoForcing, Harmonic or TimeFunction, "
                f"but is {type(self.forcing).__name__}."
            )

    @property
    def m(self):
        """The impact mass in kg."""
        return self.damper.mu * self.structure.M
