r"""What every piecewise-linear model shares: regimes, the state layout, `LinearModel`, resets.

Regimes are numbered 0 (free flight, $|y| \le d/2$), 1 (contact with the right wall,
$y > d/2$) and 2 (contact with the left wall, $y < -d/2$). The wall sign is $s = +1$ for the
right wall and $-1$ for the left; the penetration is $\delta_s = s\,y - d/2$.

For the piecewise-linear scenes (Kelvin-Voigt, clamped or not, or the restitution rule; free or
harmonic forcing) each regime is a homogeneous linear ODE $\dot z = A_r z$ in the state
$z = (x_1, v_1, x_2, v_2, d/2, u, w)$, where the constant $d/2$ carries the wall offset and
$(u, w) = (F/M)(\cos, \sin)(\Omega t + \phi)$ carry harmonic forcing (left out when unforced).
Every switching function is a minimum of linear forms in $z$.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .._contact import Clamped, Restitution, is_piecewise_linear, unclamped
from .._scene import Harmonic, NoForcing, Scene

FREE, RIGHT, LEFT = 0, 1, 2
WALL_SIGN = (0.0, 1.0, -1.0)

# state indices
X1, V1, X2, V2, H, U, W = range(7)


class LinearModel(eqx.Module):
    r"""The exact route's view of a piecewise-linear scene (see the module docstring).

    - `A`: (3, n, n) regime matrices.
    - `pieces`: (3, 2, 2, n) for each regime and guard, two linear forms whose minimum times
      `sign` is the guard function $\\ell$; the regime holds while $\\ell > 0$.
    - `sign`: (3, 2) +1 or -1; `valid`: (3, 2) which guards exist.
    - `target`: (3, 2) regime entered when the guard fires.
    - `reset`: (3, 2, n, n) map applied to the state when the guard fires (identity except for
      the restitution rule).
    - `z0`: (n,) initial state.
    - `c_x1`, `c_v1`: (n,) linear forms giving the structure's displacement and velocity at
      the damper ($x_1$, $\dot x_1$; on a beam $W(x_0)$ and its rate); `c_tip` the output
      displacement (the beam's tip; $x_1$ on an SDOF).
    - `Q_energy`, `Q_diss`, `P_ext`: (n, n) forms of the structural energy
      $\tfrac12 z^T Q z$, the structural dissipation rate $z^T Q_d z$ and the external power
      $z^T P z$.
    - `omega_max`, `mu_eff`: the fastest free frequency and the effective mass ratio at the
      damper (they size the search grid).
    - `clamped`: whether the guards' second pieces differ from their first (the clamped law's
      force; otherwise both pieces are the penetration, and the search evaluates one).
    """

    A: jnp.ndarray
    pieces: jnp.ndarray
    sign: jnp.ndarray
    valid: jnp.ndarray
    target: jnp.ndarray
    reset: jnp.ndarray
    z0: jnp.ndarray
    k1_over_m: jnp.ndarray
    c1_over_m: jnp.ndarray
    m: jnp.ndarray
    c_x1: jnp.ndarray
    c_v1: jnp.ndarray
    c_tip: jnp.ndarray
    Q_energy: jnp.ndarray
    Q_diss: jnp.ndarray
    P_ext: jnp.ndarray
    omega_max: jnp.ndarray
    mu_eff: jnp.ndarray
    forced: bool = eqx.field(static=True)
    restitution: bool = eqx.field(static=True)
    clamped: bool = eqx.field(static=True, default=False)  # whether a guard's two pieces differ

    @property
    def n(self):
        return self.z0.shape[0]


def _unit(n, i):
    return jnp.zeros(n).at[i].set(1.0)


def impulse_reset(a, g, alpha):
    r"""Restitution as a rank-one reset: the relative velocity $a^T z$ reverses and scales by
    $\alpha$ under an impulse $J$ along $g$ ($z \to z + J g$):
    $R = I - (1 + \alpha)\, g a^T / (a^T g)$."""
    return jnp.eye(a.shape[0]) - (1.0 + alpha) * jnp.outer(g, a) / jnp.dot(a, g)


def restitution_matrix(mu, alpha, n):
    """The reset of Eqs. 3-4 as an (n, n) map on a state whose entries 1 and 3 are v1 and v2
    (the hybrid route's y): momentum kept, relative velocity reversed and scaled by alpha. The
    SDOF case of `impulse_reset` (an impulse J moves v1 by J/M and v2 by -J/m = -J/(mu M))."""
    e1, e2 = _unit(n, V1), _unit(n, V2)
    return impulse_reset(e2 - e1, mu * e1 - e2, alpha)


def unsupported(scene: Scene) -> str | None:
    """Why the scene has no piecewise-linear model (so the exact route cannot run it), or None:
    a contact law that is not piecewise linear, or a forcing other than none or `Harmonic`."""
    law = scene.damper.contact
    if not is_piecewise_linear(law):
        inner = f"({type(unclamped(law)).__name__})" if isinstance(law, Clamped) else ""
        return (f"the exact route needs a piecewise-linear contact law (KelvinVoigt, Clamped(KelvinVoigt), "
                f"Restitution), not {type(law).__name__}{inner}")
    if not isinstance(scene.forcing, (NoForcing, Harmonic)):
        return f"the exact route handles no forcing or Harmonic, not {type(scene.forcing).__name__}"
    return None


def _contact_law(scene: Scene):
    """(restitution, clamped, Kelvin-Voigt law or None), refusing scenes without a linear model
    (`unsupported`)."""
    reason = unsupported(scene)
    if reason is not None:
        raise NotImplementedError(reason + "; use route=Hybrid(...).")
    law = scene.damper.contact
    restitution = isinstance(law, Restitution)
    return restitution, isinstance(law, Clamped), (None if restitution else unclamped(law))


def assemble(scene, free, c_x1, c_v1, b, g, z0, **fields) -> LinearModel:
    r"""The regimes of an impact damper on any linear structure.

    `free` is the free-flight matrix (structure and forcing; the impact mass's rows are set
    here), `c_x1`/`c_v1` the structure's displacement/velocity at the damper, `b` how the
    contact acceleration of the impact mass, $f$ (force $m f$ on the structure), enters the
    structure's rows, `g` the state change per unit impulse on the structure (restitution).
    """
    restitution, clamped, kv = _contact_law(scene)
    n = free.shape[0]
    free = free.at[X2, V2].set(1.0)
    if restitution:
        w1sq, c1m = jnp.zeros(()), jnp.zeros(())
    else:
        w1sq, c1m = kv.omega1**2, 2.0 * kv.zeta1 * kv.omega1
    e_x2, e_v2, e_h = _unit(n, X2), _unit(n, V2), _unit(n, H)

    def contact(s):
        # relative acceleration per unit impact mass, f = w1^2 (s delta) + c1/m (v2 - v1):
        # the impact mass gets -f, the structure m f distributed by b
        f = w1sq * (e_x2 - c_x1 - s * e_h) + c1m * (e_v2 - c_v1)
        return free + jnp.outer(b, f) - jnp.outer(e_v2, f)

    A = jnp.stack([free, contact(1.0), contact(-1.0)])

    def wall_pieces(s):
        delta = s * (e_x2 - c_x1) - e_h
        if clamped:
            g_ = delta + (c1m / w1sq) * s * (e_v2 - c_v1)  # (k1 delta + c1 delta') / k1
            return jnp.stack([delta, g_])
        return jnp.stack([delta, delta])

    pr, pl = wall_pieces(1.0), wall_pieces(-1.0)
    dummy = jnp.stack([_unit(n, X1), _unit(n, X1)])
    pieces = jnp.stack([jnp.stack([pr, pl]), jnp.stack([pr, dummy]), jnp.stack([pl, dummy])])
    sign = jnp.array([[-1.0, -1.0], [1.0, 1.0], [1.0, 1.0]])
    valid = jnp.array([[True, True], [True, False], [True, False]])
    if restitution:
        target = jnp.array([[FREE, FREE], [FREE, FREE], [FREE, FREE]])
        R = impulse_reset(e_v2 - c_v1, g - e_v2 / scene.m, scene.damper.contact.alpha)
        reset = jnp.broadcast_to(R, (3, 2, n, n))
    else:
        target = jnp.array([[RIGHT, LEFT], [FREE, FREE], [FREE, FREE]])
        reset = jnp.broadcast_to(jnp.eye(n), (3, 2, n, n))
    return LinearModel(A=A, pieces=pieces, sign=sign, valid=valid, target=target, reset=reset, z0=z0,
                       k1_over_m=w1sq, c1_over_m=c1m, m=scene.m, c_x1=c_x1, c_v1=c_v1,
                       forced=isinstance(scene.forcing, Harmonic), restitution=restitution, clamped=clamped,
                       **fields)


def mechanical_energy(model: LinearModel, z, regime):
    """Structural energy, impact-mass kinetic energy and contact potential energy at `z`."""
    m = model.m
    e_struct = 0.5 * jnp.einsum("...i,ij,...j->...", z, model.Q_energy, z)
    ke2 = 0.5 * m * z[..., V2] ** 2
    s = jnp.asarray(WALL_SIGN)[regime]
    delta = s * (z[..., X2] - z @ model.c_x1) - z[..., H]
    pe = jnp.where(regime == FREE, 0.0, 0.5 * m * model.k1_over_m * delta**2)
    return e_struct, ke2, pe


def initial_regime(model: LinearModel, z0):
    """The regime the initial state lies in, resolving a start on a wall by the motion.

    A start exactly on a switching surface is assigned by the sign of the first non-zero
    derivative of the switching function under free flight.
    """
    Af = model.A[FREE]
    dz, ddz = Af @ z0, Af @ (Af @ z0)
    regime = jnp.asarray(FREE)
    for wall, guard in ((RIGHT, 0), (LEFT, 1)):
        p = model.pieces[FREE, guard]
        vals = p @ z0
        k = jnp.argmin(vals)
        phi, dphi, ddphi = vals[k], (p @ dz)[k], (p @ ddz)[k]
        inside = (phi > 0) | ((phi == 0) & ((dphi > 0) | ((dphi == 0) & (ddphi > 0))))
        regime = jnp.where(inside, wall, regime)
    return regime
