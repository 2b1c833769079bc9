"""The exact route's interface: `Exact` (its arguments, `prepare`, and `run`, which is the
search followed by the replay) and the sizing of its tables (`levels_for`)."""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._contact import KelvinVoigt
from ..._model import FREE, RIGHT, linear_model
from ..._model.base import unsupported
from ..._results import RESULTS, record
from ..._trajectory import EnergyAccount, Impacts, Trajectory
from ..base import AbstractRoute
from ._forward import needed_inputs
from ._kernels import _no_tangents
from ._replay import replay, tables
from ._search import _DEFAULT_EVENTS, Found, _buffer_size, _grid_steps, search
from ._tables import _FORMS, _LEVELS, _MAX_LEVELS, _MIN_LEVELS, _K_REPLAY, _N_GRID_REPLAY

FORMS = _FORMS  # the quadratic forms the replay can integrate (`Exact(forms=...)`)

class Exact(AbstractRoute):
    """Exact propagation of piecewise-linear scenes by matrix exponentials.

    **Arguments:**
    - `n_grid`: search grid points per shortest period of each regime (default 32). It bounds
      nothing about accuracy (there is no step error); it sets how finely the search looks for
      sign changes and interior extrema of the switching functions.
    - `block`: look-ahead grid points evaluated at once (default 8: scene 1's RMS objective
      took 1.16 ms at 8, 1.18 at 4, 1.25 at 16 and 1.38 at 32, one-off runs in one process).
      Grid states are products from the block's start, so the block changes them at round-off;
      how far that carries depends on the scene's conditioning (scene 1's 1000-clearance sweep:
      the RMS of 191 clearances moved by more than 1e-9 relative between blocks 32 and 8, at
      most 2.8e-4, where the rattling is chaotic; the gradient at the reference, 4e-8).
    - `contact_block`: the same for a lone trajectory's blocks in a contact regime (default 24;
      a batched search, under `jax.vmap` or `jd.sweep(..., vectorize=k)` with k > 1, scans `block`
      points in every regime). A contact lasts about half a period of the contact's fastest
      mode, some 16 to 18 of its grid steps (scene 1: 17-18), so a block of 24 points usually
      finds the exit in the contact's first iteration, where blocks of 8 took three (*one-off*,
      `lax.map` over 200 clearances of scene 1's RMS: 175 us a member against 185 us, and 173
      against 186 in a second process). Like `block`, it moves grid states at round-off only.
    - `max_events`: size of the event buffer, a static bound on the number of switches in
      [0, t1] (each contact is two). None (the default) compiles 256 and lets `simulate` grow it
      (fourfold, up to 65536) when a trajectory needs more; a number fixes it, and exceeding it
      raises an error that says so (or, with `throw=False`, sets `RESULTS.max_events_reached`).
    - `throw`: whether a failed solve raises (default) or returns its status in
      `Trajectory.result` with NaN values (`simulate(..., throw=...)` sets it).
    - `graze_margin`: interior minima whose Hermite estimate lies within
      `graze_margin * dt^2 * |l''|` of zero are resolved exactly (default 1e-2, about 100x the
      cubic interpolation error at n_grid = 32).
    - `levels`: levels of the replay's tables, which reach 32^levels steps of 1/32 of a
      regime's fastest period (a segment, or the span from the last switch to a save time, may
      be no longer). None (the default) lets `prepare` size them to [0, t1] where the scene's
      horizon and regimes are concrete (`levels_for`: 4, 6 or 8; scene 1 over 20 periods: 4),
      and compiles 6 where they are traced (`jd.sweep` sizes them from its members' values
      first, `objective_fn(...).for_sweep`); a number (1 to 8) fixes them. Each level costs
      every segment a few small products (`python experiments/table_levels.py`: scene 1's RMS
      1.19 ms at 6 levels, 1.00 ms at 4).
    - `linear`: set by `prepare` (which `simulate` calls outside jit) when the scene is
      exactly the linear system of Eqs. 5-6 (d a concrete zero, unclamped Kelvin-Voigt): the
      horizon is then one matrix exponential, and no impacts are recorded (the walls coincide;
      every zero crossing of y would be one). Setting it by hand for any other scene is refused.
    - `stack_forms`: integrate the quadratic forms (x1^2, tip^2, energy, the two dissipation
      rates, external power; those `forms` names) as one stacked array (default False: each its own,
      so that a jitted metric computes only the ones it reads). `simulate` sets it where it is
      called outside jit, which returns every output: the stacked tables and integrals compile
      once where the separate ones compile six times (performance page, item 10).
    - `forms`: the names of the quadratic forms to integrate, a subset of `FORMS` (None, the
      default: all six). The `Trajectory` fields of a form left out are NaN (`int_x1_sq`
      needs "x1sq", `int_tip_sq` "tipsq", `int_energy` and `int_energy_ts` "energy",
      `energy.dissipated_structure` "d_struct", `energy.dissipated_contact` "d_contact",
      `energy.external_work` "w_ext"). `objective_fn` sets it to the forms its metric reads:
      a form left out is not traced at all, where jit's dead-code elimination drops it only
      after tracing (performance page, item 12).
    """

    n_grid: int = eqx.field(static=True, default=32)
    block: int = eqx.field(static=True, default=8)
    contact_block: int = eqx.field(static=True, default=24)
    max_events: int | None = eqx.field(static=True, default=None)
    graze_margin: float = eqx.field(static=True, default=1e-2)
    linear: bool = eqx.field(static=True, default=False)
    throw: bool = eqx.field(static=True, default=True)
    levels: int | None = eqx.field(static=True, default=None)
    stack_forms: bool = eqx.field(static=True, default=False)
    forms: tuple[str, ...] | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if self.n_grid < 8:
            raise ValueError(f"Argument `n_grid` must be >= 8, but is {self.n_grid}.")
        if self.block < 1:
            raise ValueError(f"Argument `block` must be >= 1, but is {self.block}.")
        if self.contact_block < 1:
            raise ValueError(f"Argument `contact_block` must be >= 1, but is {self.contact_block}.")
        if self.max_events is not None and (isinstance(self.max_events, bool) or not isinstance(self.max_events, int)
                                            or self.max_events < 1):
            raise ValueError(f"Argument `max_events` must be None (sized by simulate) or an integer >= 1, but is "
                             f"{self.max_events!r}.")
        if self.levels is not None and (isinstance(self.levels, bool) or not isinstance(self.levels, int)
                                        or not 1 <= self.levels <= _MAX_LEVELS):
            raise ValueError(f"Argument `levels` must be None (sized by prepare) or an integer in [1, {_MAX_LEVELS}], "
                             f"but is {self.levels!r}.")
        if self.forms is not None and (not isinstance(self.forms, tuple) or not set(self.forms) <= set(_FORMS)):
            raise ValueError(f"Argument `forms` must be None (all) or a tuple of names among {_FORMS}, but is "
                             f"{self.forms!r}.")

    @property
    def events(self) -> int:
        """The event buffer this route compiles with: `max_events`, or 256 where it is None (then
        `simulate` grows it on overflow)."""
        return _DEFAULT_EVENTS if self.max_events is None else self.max_events

    @property
    def table_levels(self) -> int:
        """The replay tables' levels this route compiles with: `levels`, or 6 where it is None."""
        return _LEVELS if self.levels is None else self.levels

    def prepare(self, scene):
        """`linear=True` where the scene is exactly the linear system of Eqs. 5-6 (`is_linear`:
        a concrete d = 0 with the unclamped law): the horizon is then one matrix exponential.
        `levels`, where None, sized to [0, t1] (`levels_for`) when that is concrete."""
        route = self
        if not route.linear and is_linear(scene):
            route = dataclasses.replace(route, linear=True)
        if route.levels is None:
            n = levels_for(scene)
            if n is not None:
                route = dataclasses.replace(route, levels=n)
        return route

    def supports(self, scene):
        return unsupported(scene)

    def run(self, scene, ts):
        model = linear_model(scene)  # raises NotImplementedError for scenes it cannot handle
        t1 = scene.t1
        E = _buffer_size(self.events)
        if self.linear and not isinstance(scene.damper.contact, KelvinVoigt):
            raise ValueError("Exact(linear=True) needs d = 0 and the unclamped KelvinVoigt law.")
        tb = tables(scene, levels=self.table_levels, stacked=self.stack_forms,
                    forms=_FORMS if self.forms is None else self.forms)
        if self.linear:
            t1 = eqx.error_if(t1, scene.damper.d != 0, "Exact(linear=True) needs d = 0.")
            # d = 0 with the unclamped law: both contact regimes are the same linear system
            # (Eqs. 5-6), so the whole horizon is one matrix exponential and there is no switch
            none = jnp.zeros((E,), dtype=jnp.int64)
            found = Found(r0=jnp.asarray(RIGHT), T=jnp.full((E,), jnp.inf), Gd=none, Pc=none,
                          Zs=jnp.zeros((E, model.n)), n_events=jnp.asarray(0), overflow=jnp.asarray(False))
        else:
            # the search is traced without tangents: stopping the gradient at its inputs, not
            # only at its outputs, spares jax.grad a linearisation (and jacfwd a tangent-carrying
            # while loop) of an event search whose derivatives are all discarded
            # at the default grid the search's propagators e^{A k dt} (k <= block) and Taylor
            # tables are the replay tables' first level and Taylor tables, the same
            # computation: read from there, they are traced and compiled once
            grid = None
            points = max(self.block, self.contact_block)
            if self.n_grid == _N_GRID_REPLAY and points <= _K_REPLAY:
                grid = (tb.P[0, :, : points + 1], tb.TP)
            model_s, scene_s, t1_s, grid_s = _no_tangents((model, scene, t1, grid))
            found = search(model_s, scene_s, t1_s, n_grid=self.n_grid, block=self.block,
                           contact_block=self.contact_block, events=self.events,
                           graze_margin=self.graze_margin, grid=grid_s)
        result = RESULTS.successful
        t1, result = record(
            self.throw, t1, result, found.overflow, RESULTS.max_events_reached,
            f"Exact route: more than max_events={self.events} switching events in [0, t1]. "
            "Pass Exact(max_events=...) larger, or shorten t1. (An inelastic restitution rule "
            "with the impact mass resting on a wall chatters without end: use a "
            "Kelvin-Voigt contact for that scene.)",
        )
        if model.restitution:
            t1, result = record(
                self.throw, t1, result, found.r0 != FREE, RESULTS.initial_penetration,
                "The initial state penetrates a wall (|x2 - x1| > d/2), which the rigid-wall "
                "restitution rule cannot start from.",
            )
        traj, result = replay(model, ts, t1, found, tb, throw=self.throw, result=result)
        return self.finish(traj, result)


def _min_step(scene):
    return jnp.min(_grid_steps(linear_model(scene), scene, _N_GRID_REPLAY))


_min_step_jit = eqx.filter_jit(_min_step)


def _reads_any(fn, treedef, leaves, which) -> bool:
    """Whether `fn(tree)` (tree = `treedef` of `leaves`) reads any of the leaves flagged in
    `which` (`_forward.needed_inputs` of its jaxpr)."""
    closed = jax.make_jaxpr(lambda *xs: fn(jax.tree_util.tree_unflatten(treedef, xs)))(*leaves)
    return any(n and w for n, w in zip(needed_inputs(closed.jaxpr), which))


def _form_fields(traj):
    """The fields of a `Trajectory` that each quadratic form of the replay gives."""
    return {"x1sq": [traj.int_x1_sq], "tipsq": [traj.int_tip_sq], "energy": [traj.int_energy, traj.int_energy_ts],
            "d_struct": [traj.energy.dissipated_structure], "d_contact": [traj.energy.dissipated_contact],
            "w_ext": [traj.energy.external_work]}


def forms_read(metric) -> tuple[str, ...] | None:
    """The quadratic forms (names in `FORMS`) whose `Trajectory` fields `metric` (a function of
    a trajectory to an array) reads: its jaxpr on a stand-in trajectory (two save times, eight
    impact slots, every leaf an input), walked by `_forward.needed_inputs`. None where the metric does
    not trace on the stand-in (then every form is integrated)."""
    two, eight = (lambda: jnp.ones(2)), (lambda: jnp.ones(8))
    traj = Trajectory(
        ts=two(), x1=two(), v1=two(), x2=two(), v2=two(),
        impacts=Impacts(t_start=eight(), t_end=eight(), wall=jnp.ones(8, jnp.int64), v_rel_before=eight(),
                        v_rel_after=eight(), valid=jnp.ones(8, bool)),
        energy=EnergyAccount(*(two() for _ in range(6))),
        int_x1_sq=jnp.ones(()), int_energy=jnp.ones(()), t1=jnp.ones(()), n_events=jnp.ones((), jnp.int64),
        int_energy_ts=two(), x_tip=two(), int_tip_sq=jnp.ones(()),
    )
    leaves, treedef = jax.tree_util.tree_flatten(traj)
    try:
        closed = jax.make_jaxpr(lambda *xs: metric(jax.tree_util.tree_unflatten(treedef, xs)))(*leaves)
    except Exception:  # noqa: BLE001 (a metric that needs a real trajectory: integrate everything)
        return None
    needed = {id(x) for x, n in zip(leaves, needed_inputs(closed.jaxpr)) if n}
    fields = _form_fields(traj)
    return tuple(name for name in _FORMS if any(id(x) in needed for x in fields[name]))


def levels_for(scene, t1=None) -> int | None:
    """The fewest replay-table levels that reach a segment as long as `t1` (default the scene's
    horizon) in the scene's fastest regime: the smallest L with 32^L > t1/h_min, rounded up to 4,
    6 or 8, so that a loop over horizons or contact stiffnesses compiles few variants (4 reach
    10^6 steps: scene 1 over 20 periods needs 4e4, a stability-map cell at omega1/omega = 1e4,
    zeta1 0.5, over 2 periods 1.1e6). None where the horizon or a regime's parameters are traced
    (under jit), so that they cannot be read."""
    t1 = scene.t1 if t1 is None else t1
    if isinstance(t1, jax.core.Tracer):
        return None
    leaves, treedef = jax.tree_util.tree_flatten(scene)
    traced = [isinstance(x, jax.core.Tracer) for x in leaves]
    if any(traced):
        # under a trace (once per compilation): the step is computed where it depends on no
        # traced value (a sweep over d still sizes its tables), by the jitted function on the
        # concrete leaves with zeros for the traced ones, which it does not read
        # (`_reads_any`). Computing it op by op here instead (`jax.ensure_compile_time_eval`)
        # dispatched a hundred small eager computations: 1.25 s of the first call of scene
        # 1's RMS objective in (zeta1, x20, d), whose whole trace took 3.0 s
        if _reads_any(_min_step, treedef, leaves, traced):
            return None
        leaves = [np.zeros(x.aval.shape, x.aval.dtype) if t else x for x, t in zip(leaves, traced)]
        with jax.ensure_compile_time_eval():
            h = _min_step_jit(jax.tree_util.tree_unflatten(treedef, leaves))
    else:
        h = _min_step_jit(scene)  # (one small compilation per kind of scene; eagerly ~11 ms a call)
    return levels_for_steps(float(t1) / float(h))


def levels_for_steps(steps) -> int | None:
    """`levels_for`'s rule: the fewest levels whose tables reach `steps` grid steps (32^L >
    steps), rounded up to 4, 6 or 8; None where `steps` is not finite."""
    steps = float(steps)
    if not math.isfinite(steps):
        return None
    L = 1
    while L < _MAX_LEVELS and float(_K_REPLAY) ** L <= steps:
        L += 1
    return min(max(L + L % 2, _MIN_LEVELS), _MAX_LEVELS)  # few variants: scenes share compilations


@eqx.filter_jit
def member_steps(scenes):
    """Each member's horizon in grid steps of its fastest regime, for a batch of scenes (a
    scene whose leaves carry a leading member axis): what `levels_for_steps` sizes a sweep's
    tables from."""
    return jax.vmap(lambda sc: sc.t1 / _min_step(sc))(scenes)


def is_linear(scene) -> bool:
    """True when the clearance is a concrete zero and the law is the unclamped Kelvin-Voigt
    spring-dashpot: then the scene is exactly the linear system of Eqs. 5-6. A traced d (being
    differentiated) keeps the switching machinery, which is exact there too."""
    d = scene.damper.d
    if isinstance(d, jax.core.Tracer) or not isinstance(scene.damper.contact, KelvinVoigt):
        return False
    return float(d) == 0.0

