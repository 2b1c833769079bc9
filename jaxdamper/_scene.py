r"""What is simulated: the structure, the damper, the forcing, the initial state and the horizon.

Notation is the paper's (Section 2, Fig. 1): main mass $M$ with $\omega = \sqrt{k/M}$ and
$\zeta = c/(2M\omega)$; impact mass $m = \mu M$ in a clearance $d$; $y = x_2 - x_1$. The float
fields are the differentiable parameters; structural choices are static.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from ._contact import AbstractContactLaw, KelvinVoigt
from ._validate import as_float, check


class AbstractStructure(eqx.Module):
    """What the damper is attached to.

    A structure states what the rest of the package asks of it, so that no caller branches on
    its type:
    - `parameters`: its range-checked float fields (ranges in `_validate.RANGES`; `simulate`
      checks them again under jit); `kind`: its scene-file name; `label`: how messages name it.
    - `companions()`: the damper and initial-state classes that go with it.
    - `resolve(damper, forcing)`: the structure completed for a scene (a beam's `modes="auto"`).
    - `check_scene(scene)`: constraints between it, the damper and the initial state.

    Each structure's regime matrices are built in `jaxdamper._model` (`linear_model`, keyed by
    the structure's type); the hybrid and smooth routes handle `SDOF` only.
    """

    parameters: ClassVar[tuple[str, ...]] = ()
    kind: ClassVar[str] = ""
    label: ClassVar[str] = ""

    @abc.abstractmethod
    def companions(self) -> tuple[type, type]:
        """(the damper class, the initial-state class) a scene on this structure takes."""

    def resolve(self, damper, forcing) -> "AbstractStructure":
        return self

    def check_scene(self, scene) -> None:
        return None


class SDOF(AbstractStructure):
    r"""Single-degree-of-freedom structure $M\ddot x_1 + c\dot x_1 + kx_1 = F(t) + F_c$.

    **Arguments:**
    - `M`: main mass in kg, > 0.
    - `omega`: natural frequency $\sqrt{k/M}$ in rad/s, > 0.
    - `zeta`: damping ratio $c/(2M\omega)$, in [0, 1).
    """

    parameters: ClassVar[tuple[str, ...]] = ("M", "omega", "zeta")
    kind: ClassVar[str] = "sdof"
    label: ClassVar[str] = "an SDOF structure"

    M: jnp.ndarray
    omega: jnp.ndarray
    zeta: jnp.ndarray

    def __init__(self, M=1.0, omega=2 * jnp.pi, zeta=0.0):
        self.M = as_float("M", M)
        self.omega = as_float("omega", omega)
        self.zeta = as_float("zeta", zeta)

    def companions(self):
        return ImpactDamper, InitialState

    def __check_init__(self):
        check("M", self.M)
        check("omega", self.omega)
        check("zeta", self.zeta)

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

    parameters: ClassVar[tuple[str, ...]] = ("mu", "d")

    mu: jnp.ndarray
    d: jnp.ndarray
    contact: AbstractContactLaw

    def __init__(self, mu, d, contact=None):
        self.mu = as_float("mu", mu)
        self.d = as_float("d", d)
        self.contact = KelvinVoigt(omega1=2 * jnp.pi, zeta1=0.0) if contact is None else contact

    def __check_init__(self):
        check("mu", self.mu)
        check("d", self.d)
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

    def bound(self, t0, t1):
        """A bound on |F| over [t0, t1] (the hybrid route's free-flight step check). This
        default, for forces known only as functions, is twice the largest of |F| at the ends and
        the midpoint: a heuristic for a force that varies little within a solver step, not a
        bound (over a whole period of sin it is 0); override it with a true bound where one is
        known (`TimeFunction(fn, bound=...)`)."""
        f = jnp.abs(jnp.stack([self(t0), self(0.5 * (t0 + t1)), self(t1)]))
        return 2.0 * jnp.max(f)

    def knots(self):
        """Times where the force is not smooth, which the hybrid route makes step ends (diffrax's
        `step_ts`); None for a smooth force."""
        return None


class NoForcing(AbstractForcing):
    """Free vibration (the paper's case)."""

    def __call__(self, t):
        return jnp.zeros_like(jnp.asarray(t, dtype=jnp.float64))

    def bound(self, t0, t1):
        return jnp.zeros(())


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
        check("F", self.F)
        check("Omega", self.Omega)
        check("phase", self.phase)

    def __call__(self, t):
        return self.F * jnp.cos(self.Omega * t + self.phase)

    def bound(self, t0, t1):
        return jnp.abs(self.F)


class TimeFunction(AbstractForcing):
    r"""A user force `fn(t) -> N`, a JAX-traceable function. Hybrid and smooth routes only.

    **Arguments:**
    - `fn`: the force in N as a function of time in s.
    - `bound`: what the hybrid route's free-flight step check (`hybrid._GuardedController`)
      uses as $\max|F|$ over a step $[t_0, t_1]$: a number (a bound on $|F(t)|$ for every
      $t$ in $[0, t_1]$, >= 0) or a function `bound(t0, t1)` returning a bound over the step.
      With a true bound the check is rigorous, as for `Harmonic` (whose bound is $|F_0|$).
      **Without one (`None`, the default) the check is a heuristic for this forcing**: the
      bound is twice the largest $|F|$ at the step's ends and midpoint
      (`AbstractForcing.bound`), which is safe only for a force that varies little within a
      solver step; a force with content faster than the steps (a sharp pulse, a high harmonic)
      can exceed it, and a contact hidden inside such a step could then be missed. Give
      `bound=` for such forces.
    """

    fn: Callable = eqx.field(static=True)
    sup: jnp.ndarray | None
    bound_fn: Callable | None = eqx.field(static=True)

    def __init__(self, fn, bound=None):
        if not callable(fn):
            raise TypeError(f"Argument `fn` must be a function of time, but is {type(fn).__name__}.")
        self.fn = fn
        if callable(bound):
            self.sup, self.bound_fn = None, bound
        else:
            self.sup = None if bound is None else as_float("bound", bound)
            self.bound_fn = None

    def __check_init__(self):
        if self.sup is not None:
            check("bound", self.sup)

    def __call__(self, t):
        return jnp.asarray(self.fn(t), dtype=jnp.float64)

    def bound(self, t0, t1):
        """The user's bound (`bound=`) where given, else the heuristic of `AbstractForcing.bound`."""
        if self.bound_fn is not None:
            return jnp.abs(jnp.asarray(self.bound_fn(t0, t1), dtype=jnp.float64))
        if self.sup is not None:
            return self.sup
        return super().bound(t0, t1)


class SampledForce(AbstractForcing):
    r"""A force known at equally spaced times and linear in between: $F(i\,\Delta t) =$
    `values[i]`, held at the last value beyond the last sample. Hybrid and smooth routes.

    Its bound over a step is the largest $|F|$ at the samples the step touches (exact for a
    linear interpolant), so the hybrid route's free-flight check is rigorous, and the samples
    are the solver's step ends (`knots`), where the force's slope jumps.

    **Arguments:**
    - `values`: the force in N at $t_i = i\,\Delta t$, a 1-d array of at least two samples.
    - `dt`: the sample spacing $\Delta t$ in s, > 0.
    """

    values: jnp.ndarray
    dt: jnp.ndarray

    def __init__(self, values, dt):
        values = jnp.asarray(values, dtype=jnp.float64)
        if values.ndim != 1 or values.shape[0] < 2:
            raise ValueError(f"Argument `values` must be a 1-d array of >= 2 samples, but has shape {values.shape}.")
        self.values = values
        self.dt = as_float("dt", dt)

    def __check_init__(self):
        check("dt", self.dt)

    def _index(self, t):
        s = jnp.clip(t / self.dt, 0.0, self.values.shape[0] - 1.0)
        i = jnp.clip(jnp.floor(s), 0, self.values.shape[0] - 2).astype(int)
        return i, s - i

    def __call__(self, t):
        i, frac = self._index(jnp.asarray(t, dtype=jnp.float64))
        return self.values[i] + frac * (self.values[i + 1] - self.values[i])

    def bound(self, t0, t1):
        last = self.values.shape[0] - 1
        idx = jnp.arange(last + 1)
        lo = jnp.clip(jnp.floor(jnp.minimum(t0, t1) / self.dt), 0, last)  # held at the ends
        hi = jnp.clip(jnp.ceil(jnp.maximum(t0, t1) / self.dt), 0, last)
        inside = (idx >= lo) & (idx <= hi)
        return jax.lax.stop_gradient(jnp.max(jnp.where(inside, jnp.abs(self.values), 0.0)))

    def knots(self):
        return jnp.arange(self.values.shape[0]) * self.dt


class WhiteNoise(AbstractForcing):
    r"""Gaussian white-noise force on the main mass, of two-sided spectral density $S_0$:
    $E[F(t)F(t+\tau)] = 2\pi S_0\,\delta(\tau)$ (so $\sigma_{x_1}^2 = \pi S_0/(kc)$ for the
    bare structure).

    A random process, not a function of time: `jd.h2_estimate` simulates realisations of it
    (`realisation`), and `simulate` refuses it. In the linear limit `jd.h2_variance` needs no
    realisation (a Lyapunov equation).

    **Arguments:**
    - `S0`: the two-sided force spectral density in N^2 s/rad, > 0.
    """

    S0: jnp.ndarray

    def __init__(self, S0):
        self.S0 = as_float("S0", S0)

    def __check_init__(self):
        check("S0", self.S0)

    def __call__(self, t):
        raise TypeError(
            "A WhiteNoise forcing is a random process, not a function of time: use jd.h2_estimate "
            "for its statistics, or simulate one realisation, "
            "scene.forcing.realisation(key, n, dt) (a SampledForce)."
        )

    def bound(self, t0, t1):
        return self(t0)

    def realisation(self, key, n, dt) -> SampledForce:
        r"""`n` samples of the noise at spacing `dt`, linear in between: independent normal
        values of variance $2\pi S_0/\Delta t$, whose interpolant has the spectral density
        $S_0\,\mathrm{sinc}^4(\omega\Delta t/2)$ (flat to $-(\omega\Delta t)^2/6$ relative at
        frequency $\omega$)."""
        dt = as_float("dt", dt)
        sigma = jnp.sqrt(2.0 * jnp.pi * self.S0 / dt)
        return SampledForce(sigma * jax.random.normal(key, (int(n),), dtype=jnp.float64), dt)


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
            check(name, getattr(self, name))

    def as_array(self):
        return jnp.stack([self.x1, self.v1, self.x2, self.v2])


class CantileverBeam(AbstractStructure):
    r"""Uniform Euler-Bernoulli cantilever, clamped at $x = 0$ and free at $x = l$ (Section 4),
    reduced to its first `modes` bending modes by the assumed-mode method (Eqs. 32-33; the mode
    shapes and their stable form are in `jaxdamper._beam`).

    **Arguments:**
    - `l` (m), `rho` (kg/m^3), `E` (Pa), `S` (m^2), `I` (m^4): length, density, Young's modulus,
      cross-section area and second moment of area, each > 0.
    - `zeta`: modal damping ratio, in [0, 1): one value for every mode, or one per mode.
    - `modes`: the number of modes kept, or `"auto"` (default): the modes below three times
      the band the scene needs (the contact frequency $\sqrt{k_1/m}$, the forcing frequency,
      the first mode), resolved when the `Scene` is built.
    - `phi_dot`: base rotation rate of Eq. 29 in rad/s (default 0: the paper's "halted state");
      `hub`: hub radius $a$ of Eq. 29 in m. The centrifugal stiffening is then a constant modal
      stiffness matrix (`_beam.rotation_stiffness`).
    """

    parameters: ClassVar[tuple[str, ...]] = ("l", "rho", "E", "S", "I")
    kind: ClassVar[str] = "cantilever"
    label: ClassVar[str] = "a cantilever beam"

    l: jnp.ndarray
    rho: jnp.ndarray
    E: jnp.ndarray
    S: jnp.ndarray
    I: jnp.ndarray
    zeta: jnp.ndarray
    phi_dot: jnp.ndarray
    hub: jnp.ndarray
    modes: int | str = eqx.field(static=True)
    rotating: bool = eqx.field(static=True)

    def __init__(self, l, rho, E, S, I, zeta=0.0, modes="auto", phi_dot=0.0, hub=0.0):
        self.l = as_float("l", l)
        self.rho = as_float("rho", rho)
        self.E = as_float("E", E)
        self.S = as_float("S", S)
        self.I = as_float("I", I)
        self.zeta = jnp.asarray(zeta, dtype=jnp.float64)
        self.phi_dot = as_float("phi_dot", phi_dot)
        self.hub = as_float("hub", hub)
        if modes != "auto":
            if isinstance(modes, bool) or not isinstance(modes, int) or modes < 1:
                raise ValueError(f"Argument `modes` must be 'auto' or an integer >= 1, but is {modes!r}.")
        self.modes = modes
        from ._validate import _concrete

        pd = _concrete(self.phi_dot)
        self.rotating = pd is None or pd != 0.0  # a traced rate keeps the term

    def companions(self):
        return BeamDamper, BeamInitial

    def resolve(self, damper, forcing):
        if self.modes == "auto" and isinstance(damper, BeamDamper):
            return self.with_modes(_auto_modes(self, damper, forcing))
        return self

    def check_scene(self, scene):
        from ._validate import _concrete

        lv, x0 = _concrete(self.l), _concrete(scene.damper.x0)
        if lv is not None and x0 is not None and not float(x0) <= float(lv):
            raise ValueError(f"Argument `x0` must be in [0, l] = [0, {float(lv)}] m, but is {float(x0)}.")
        at = scene.initial.at
        if at is not None and lv is not None and _concrete(at) is not None and not float(at) <= float(lv):
            raise ValueError(f"Argument `at` (impulse position) must be in [0, l] = [0, {float(lv)}] m, "
                             f"but is {float(at)}.")

    def __check_init__(self):
        for name in ("l", "rho", "E", "S", "I"):
            check(name, getattr(self, name))
        if self.zeta.ndim > 1:
            raise ValueError(f"Argument `zeta` must be a number or a list of one per mode, but has shape {self.zeta.shape}.")
        if not isinstance(self.zeta, jax.core.Tracer):
            import numpy as _np

            zc = _np.asarray(self.zeta)
            from ._validate import RANGES, _inside

            r = RANGES["zeta"]
            if not all(math.isfinite(z) and _inside(z, r.lo, r.hi, r.lo_open, r.hi_open) for z in zc.reshape(-1)):
                raise ValueError(f"Argument `zeta` must be {r.describe()} for every mode, but is {zc.tolist()}.")
            if self.modes != "auto" and zc.ndim == 1 and zc.shape[0] != self.modes:
                raise ValueError(f"Argument `zeta` has {zc.shape[0]} values for {self.modes} modes.")
        check("phi_dot", self.phi_dot)
        check("hub", self.hub)

    @property
    def n_modes(self) -> int:
        if self.modes == "auto":
            raise ValueError("The number of modes is resolved when the Scene is built (modes='auto').")
        return int(self.modes)

    @property
    def beta(self):
        """Roots $k_i l$ of the frequency equation, as a numpy array (static)."""
        from ._beam import frequency_roots

        return frequency_roots(self.n_modes)

    @property
    def omega(self):
        """Natural frequencies of the bare beam in rad/s (without rotation)."""
        from ._beam import natural_frequencies

        return natural_frequencies(self.beta, self.l, self.rho, self.E, self.S, self.I)

    @property
    def modal_mass(self):
        r"""$\int_0^l \rho S\psi_i^2 dx = \rho S l$ for every mode (the shapes' normalisation)."""
        return self.rho * self.S * self.l

    @property
    def zetas(self):
        return jnp.broadcast_to(self.zeta, (self.n_modes,))

    def with_modes(self, n: int) -> "CantileverBeam":
        return CantileverBeam(self.l, self.rho, self.E, self.S, self.I, self.zeta, int(n), self.phi_dot, self.hub)


class BeamDamper(eqx.Module):
    r"""An impact mass of `m` kg at `x0` m from the clamped end of a beam, in a clearance `d`
    (the paper's $\Delta$), with a contact law (`KelvinVoigt(omega1, zeta1)` with
    $\omega_1 = \sqrt{K_I/m}$, $\zeta_1 = C_I/(2\sqrt{K_I m})$; `KelvinVoigt.from_stiffness(K_I, C_I, m)`
    builds it from Table 1's constants). The walls sit at $y = \pm d/2$ with
    $y = V - W(x_0)$ (the paper's Cases I-II put them at $W - V = 0$ and $\Delta$: the same
    clearance, shifted by $d/2$)."""

    parameters: ClassVar[tuple[str, ...]] = ("m", "x0", "d")

    m: jnp.ndarray
    x0: jnp.ndarray
    d: jnp.ndarray
    contact: AbstractContactLaw

    def __init__(self, m, x0, d, contact=None):
        self.m = as_float("m", m)
        self.x0 = as_float("x0", x0)
        self.d = as_float("d", d)
        self.contact = KelvinVoigt(omega1=1.0, zeta1=0.0) if contact is None else contact

    def __check_init__(self):
        check("m", self.m)
        check("x0", self.x0)
        check("d", self.d)
        if not isinstance(self.contact, AbstractContactLaw):
            raise TypeError(f"Argument `contact` must be a contact law, but is {type(self.contact).__name__}.")


class BeamInitial(eqx.Module):
    r"""Initial state of a beam scene: an impulse `P` (N s) at `at` (m from the clamp; default
    the tip), an initial static deflection with tip value `tip` (m) under a tip load, the
    impact mass's displacement `y0` (m) relative to the beam at $x_0$ (0: centred in its
    clearance) and its absolute velocity `v2` (m/s; 0: at rest). `qdot0` adds initial modal
    velocities $\dot q_i(0)$ of the first modes (one mode alone: the SDOF studies' initial
    condition carried onto the beam).

    An impulse sets the beam's velocity to a delta function at `at`: its modal series does not
    converge pointwise, so the impact mass is not given "the beam's velocity" at $x_0$ (that
    would depend on the number of modes); the hammer strikes the beam, the mass is at rest."""

    P: jnp.ndarray
    at: jnp.ndarray | None
    tip: jnp.ndarray
    y0: jnp.ndarray
    v2: jnp.ndarray
    qdot0: jnp.ndarray

    def __init__(self, P=0.0, at=None, tip=0.0, y0=0.0, v2=0.0, qdot0=()):
        self.P = as_float("P", P)
        self.at = None if at is None else as_float("at", at)
        self.tip = as_float("tip", tip)
        self.y0 = as_float("y0", y0)
        self.v2 = as_float("v2", v2)
        self.qdot0 = jnp.asarray(qdot0, dtype=jnp.float64).reshape(-1)

    def __check_init__(self):
        for name in ("P", "tip", "y0", "v2"):
            check(name, getattr(self, name))
        if not isinstance(self.qdot0, jax.core.Tracer):
            import numpy as _np

            if not _np.all(_np.isfinite(_np.asarray(self.qdot0))):
                raise ValueError(f"Argument `qdot0` must be finite, but is {_np.asarray(self.qdot0).tolist()}.")
        if self.at is not None:
            check("at", self.at)


class Scene(eqx.Module):
    """Everything a simulation needs: structure, damper, forcing, initial state and horizon.

    **Arguments:**
    - `structure`: an `SDOF`, or a `CantileverBeam` (then `damper` is a `BeamDamper` and
      `initial` a `BeamInitial`; the beam's `modes="auto"` is resolved here).
    - `damper`: an `ImpactDamper` (or `BeamDamper`).
    - `initial`: an `InitialState` (or `BeamInitial`).
    - `t1`: horizon in s, > 0 (the simulation covers [0, t1]).
    - `forcing`: `NoForcing()` (default), `Harmonic(...)`, `TimeFunction(...)`, `SampledForce(...)`
      or `WhiteNoise(...)` (for `h2_estimate`; `simulate` takes a realisation of it).

    Example:
        >>> import jaxdamper as jd
        >>> scene = jd.Scene(
        ...     structure=jd.SDOF(M=1.0, omega=6.283185307179586, zeta=0.01),
        ...     damper=jd.ImpactDamper(mu=0.05, d=0.08, contact=jd.KelvinVoigt(314.16, 0.1)),
        ...     initial=jd.InitialState(v1=1.0, v2=1.0),
        ...     t1=5.0,
        ... )
    """

    structure: AbstractStructure
    damper: ImpactDamper | BeamDamper
    initial: InitialState | BeamInitial
    t1: jnp.ndarray
    forcing: AbstractForcing

    def __init__(self, structure, damper, initial, t1, forcing=None):
        self.forcing = NoForcing() if forcing is None else forcing
        if isinstance(structure, AbstractStructure):
            structure = structure.resolve(damper, self.forcing)
        self.structure = structure
        self.damper = damper
        self.initial = initial
        self.t1 = as_float("t1", t1)

    @property
    def is_beam(self) -> bool:
        """Whether the structure is a `CantileverBeam` (a convenience for users; the package asks
        the structure itself, `AbstractStructure`)."""
        return isinstance(self.structure, CantileverBeam)

    def __check_init__(self):
        check("t1", self.t1)
        if not isinstance(self.structure, AbstractStructure):
            raise TypeError(
                f"Argument `structure` must be an SDOF or a CantileverBeam, but is {type(self.structure).__name__}."
            )
        for arg, cls in zip(("damper", "initial"), self.structure.companions()):
            if not isinstance(getattr(self, arg), cls):
                raise TypeError(f"Argument `{arg}` on {self.structure.label} must be of type {cls.__name__}, "
                                f"but is {type(getattr(self, arg)).__name__}.")
        self.structure.check_scene(self)
        if not isinstance(self.forcing, AbstractForcing):
            raise TypeError(
                "Argument `forcing` must be a forcing (NoForcing, Harmonic, TimeFunction, SampledForce or "
                f"WhiteNoise), but is {type(self.forcing).__name__}."
            )

    @property
    def m(self):
        """The impact mass in kg."""
        if isinstance(self.damper, BeamDamper):
            return self.damper.m
        return self.damper.mu * self.structure.M


def _auto_modes(beam: CantileverBeam, damper: BeamDamper, forcing) -> int:
    """Modes below three times the band: contact frequency, forcing frequency, first mode."""
    from ._beam import frequency_roots, modes_for_band, natural_frequencies
    from ._contact import unclamped
    from ._validate import _concrete

    geo = [float(_concrete(getattr(beam, k))) for k in ("l", "rho", "E", "S", "I")]
    w1 = float(natural_frequencies(frequency_roots(1), *geo)[0])
    band = w1
    law = unclamped(damper.contact)
    if hasattr(law, "omega1"):
        band = max(band, float(_concrete(law.omega1)))
    elif hasattr(law, "K"):  # Hunt-Crossley: linearised scale unknown; keep the first modes only
        band = max(band, 3 * w1)
    if isinstance(forcing, Harmonic):
        band = max(band, float(_concrete(forcing.Omega)))
    return modes_for_band(band, *geo)
