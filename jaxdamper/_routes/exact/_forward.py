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
from jax.extend.core import Literal, jaxpr_as_fun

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


def forward_jacobian(build, tree):
    """`build(tree)` (a pytree of float arrays), differentiable in `tree`'s float leaves, its
    derivative taken by forward mode in the perturbed leaves it reads (see the module
    docstring). `build` must be a function of `tree` alone. It is traced once, to a jaxpr that
    the value, the walk for the leaves read and the rule's tangents all evaluate: a gradient
    traced the tables' Python code twice otherwise (0.2 s of its first call)."""
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    closed, shape = jax.make_jaxpr(lambda *xs: build(jax.tree_util.tree_unflatten(treedef, xs)),
                                   return_shape=True)(*leaves)
    reads_leaf = needed_inputs(closed.jaxpr)
    run = jaxpr_as_fun(closed)  # flat leaves -> flat outputs
    fn = jax.custom_jvp(run)

    def rule(primals, tangents):
        # the leaves that are perturbed and that the tables read (only those move the tables)
        used = [i for i, t in enumerate(tangents) if not isinstance(t, SymbolicZero) and reads_leaf[i]]

        def along(*ys):  # `run` as a function of the used leaves
            xs = list(primals)
            for i, y in zip(used, ys):
                xs[i] = y
            return run(*xs)

        x_used = [primals[i] for i in used]
        size = sum(int(np.size(x)) for x in x_used)
        if size == 0:  # no perturbed leaf reaches the tables
            out = run(*primals)
            return out, [jnp.zeros_like(o) for o in out]
        if size > _MAX_DIRECTIONS:  # many directions: the tables' own tangent
            return jax.jvp(along, x_used, [tangents[i] for i in used])
        # one basis tangent per scalar of the used leaves, the Jacobian by forward mode, a
        # value here (no tangent flows through it), and the tangent as its product with the
        # leaves' tangents
        basis, offset = [], 0
        for x in x_used:
            rows = np.zeros((size,) + jnp.shape(x), jnp.result_type(x))
            rows.reshape(size, -1)[offset:offset + rows[0].size] = np.eye(rows[0].size, dtype=rows.dtype)
            offset += rows[0].size
            basis.append(jnp.asarray(rows))
        if size == 1:
            out, J = jax.jvp(along, x_used, [b[0] for b in basis])
            J = [j[None] for j in J]
        else:
            out, J = jax.vmap(lambda *b: jax.jvp(along, x_used, list(b)), out_axes=(None, 0))(*basis)
        dtheta = jnp.concatenate([jnp.ravel(tangents[i]) for i in used])
        return out, [jnp.tensordot(dtheta, j, axes=1) for j in J]

    fn.defjvp(rule, symbolic_zeros=True)
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(shape), fn(*leaves))
