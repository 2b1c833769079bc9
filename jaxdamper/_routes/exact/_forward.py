r"""Derivatives of the replay's tables by forward mode, whichever mode differentiates the route.

The tables (`_tables._replay_tables`) are some ten thousand numbers built from a handful of the
scene's scalars (the contact's stiffness and damping, the masses, the structure's frequency).
A gradient in a few parameters, of which only some reach the tables (a sweep's value and
gradient in (d, zeta1, x20): zeta1 alone), needs the tables' derivative along those few
directions only. Reverse mode through the tables' construction transposes every level's
powers, products and sums and keeps their residuals; forward mode carries one tangent per
direction. `forward_jacobian` computes the tables' Jacobian in the scene's leaves that are
perturbed and that the tables read (their jaxpr says which), by forward mode, and gives the
tables' tangent as that Jacobian times the leaves' tangents: a linear map whose transpose, in
reverse mode, is one contraction per direction with the tables' cotangent.

Where more than `_MAX_DIRECTIONS` scalars would need a tangent, the tables are differentiated
as they are (their own tangent, transposed in reverse mode), which is then the cheaper."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jax.extend.core import Literal

_MAX_DIRECTIONS = 3  # forward directions above which the tables are differentiated as they are:
# scene 1's tables at 4 levels took 0.09 ms to build, 0.25 ms with one tangent (forward mode)
# and 0.54 ms for value and gradient in reverse mode (*one-off*, `lax.map` over 200 members)


def needed_inputs(jaxpr) -> list[bool]:
    """Which of `jaxpr`'s inputs its outputs (or an effect, such as a runtime check) depend on:
    a backward walk that marks every input of an equation with a marked output, so a value
    selected away by `where` still counts as read (the answer errs towards True)."""
    need = {v for v in jaxpr.outvars if not isinstance(v, Literal)}
    for eqn in reversed(jaxpr.eqns):
        if eqn.effects or any(not isinstance(v, Literal) and v in need for v in eqn.outvars):
            need.update(v for v in eqn.invars if not isinstance(v, Literal))
    return [v in need for v in jaxpr.invars]


def forward_jacobian(build, tree, probe=None):
    """`build(tree)` (a pytree of float arrays), differentiable in `tree`'s float leaves, its
    derivative taken by forward mode in the perturbed leaves it reads (see the module
    docstring). `build` must be a function of `tree` alone. `probe(tree)`: a cheaper function
    whose outputs are all that `build`'s derivative depends on, traced to find the leaves read
    (default `build` itself: the tables' trace took 0.23 s of a gradient's first call)."""
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    probe = build if probe is None else probe

    def run(*xs):
        return build(jax.tree_util.tree_unflatten(treedef, xs))

    def run_probe(*xs):
        return probe(jax.tree_util.tree_unflatten(treedef, xs))

    fn = jax.custom_jvp(run)

    def rule(primals, tangents):
        moved = [i for i, t in enumerate(tangents) if not isinstance(t, SymbolicZero)]

        def on_moved(f):  # `f` as a function of the perturbed leaves
            def g(*ys):
                xs = list(primals)
                for i, y in zip(moved, ys):
                    xs[i] = y
                return f(*xs)
            return g

        along = on_moved(run)
        x_moved = [primals[i] for i in moved]
        reads = needed_inputs(jax.make_jaxpr(on_moved(run_probe))(*x_moved).jaxpr)
        used = [k for k, r in enumerate(reads) if r]
        size = sum(int(np.size(x_moved[k])) for k in used)
        if size > _MAX_DIRECTIONS:  # many directions: the tables' own tangent
            return jax.jvp(along, x_moved, [tangents[i] for i in moved])
        if size == 0:  # no perturbed leaf reaches the tables
            out = along(*x_moved)
            return out, jax.tree_util.tree_map(jnp.zeros_like, out)
        # one basis tangent per scalar of the used leaves (zeros for the others, which the
        # tables do not read), the Jacobian by forward mode, a value here (no tangent flows
        # through it), and the tangent as its product with the leaves' tangents
        basis, coeff = [], []
        offset = 0
        for k, i in enumerate(moved):
            x = jnp.asarray(primals[i])
            rows = np.zeros((size,) + x.shape, x.dtype)
            if reads[k]:
                rows.reshape(size, -1)[offset:offset + x.size] = np.eye(x.size, dtype=x.dtype)
                coeff.append(jnp.ravel(tangents[i]))
                offset += x.size
            basis.append(jnp.asarray(rows))
        if size == 1:
            out, J = jax.jvp(along, x_moved, [b[0] for b in basis])
            J = jax.tree_util.tree_map(lambda j: j[None], J)
        else:
            out, J = jax.vmap(lambda *b: jax.jvp(along, x_moved, list(b)), out_axes=(None, 0))(*basis)
        dtheta = jnp.concatenate(coeff)
        return out, jax.tree_util.tree_map(lambda j: jnp.tensordot(dtheta, j, axes=1), J)

    fn.defjvp(rule, symbolic_zeros=True)
    return fn(*leaves)
