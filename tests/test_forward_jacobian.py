"""`forward_jacobian`: the replay tables' derivative by forward mode in the perturbed leaves
they read, whichever mode differentiates the caller. On a small function of a tree with
scalar, vector and unread leaves, every path of its rule (no direction, one, several, more
than `_MAX_DIRECTIONS`, which falls back to the function's own tangent) gives the gradient,
the forward-mode Jacobian and the batched gradient of differentiating the function as it is.
The two differ in the order of their sums only: 1e-13 relative (float64 round-off, a few
hundred ulp at most over these sums), and 1e-15 absolute for entries that are O(1) sums
cancelling to near zero (a few ulp of their O(1) terms)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdamper  # noqa: F401  (enables float64)
from jaxdamper._routes.exact import _forward
from jaxdamper._routes.exact._forward import forward_jacobian

TREE = {"a": jnp.asarray(0.3), "b": jnp.asarray(-0.7), "c": jnp.asarray([0.2, 1.1]), "u": jnp.asarray(2.0),
        "k": jnp.asarray(3)}


def build(t):  # reads a, b, c; never u (nor the integer k)
    M = jnp.stack([jnp.stack([t["a"], t["b"]]), jnp.stack([t["c"][0], t["a"] * t["b"]])])
    return {"M": jnp.sin(M) @ M, "v": jnp.exp(t["a"]) * t["c"] ** 2}


def loss(t, forward):
    out = forward_jacobian(build, t) if forward else build(t)
    return jnp.sum(out["M"] ** 3) + jnp.sum(jnp.cos(out["v"])) + t["u"] ** 2


def grads(names, forward, tree=TREE):
    def f(sub):
        return loss({**tree, **sub}, forward)

    return jax.grad(f)({n: tree[n] for n in names})


@pytest.mark.parametrize("names", [("u",), ("a",), ("a", "u"), ("a", "b"), ("c",), ("a", "b", "c")],
                         ids=["unread", "one", "one-and-unread", "two", "vector", "four-fallback"])
def test_gradient_matches_differentiating_the_function_itself(names):
    got, want = grads(names, True), grads(names, False)
    for n in names:
        np.testing.assert_allclose(np.asarray(got[n]), np.asarray(want[n]), rtol=1e-13, atol=1e-15)


def test_forward_mode_vmap_and_the_fallback_agree(monkeypatch):
    names = ("a", "c", "u")
    sub = {n: TREE[n] for n in names}

    def f(forward):
        return lambda s: loss({**TREE, **s}, forward)

    want = jax.jacfwd(f(False))(sub)
    got = jax.jacfwd(f(True))(sub)
    for n in names:
        np.testing.assert_allclose(np.asarray(got[n]), np.asarray(want[n]), rtol=1e-13, atol=1e-15)
    # a batch of trees, differentiated under vmap
    batch = {"a": jnp.asarray([0.3, 0.5]), "b": jnp.asarray([-0.7, 0.1])}

    def g(forward):
        return jax.vmap(jax.grad(lambda s: loss({**TREE, **s}, forward)))(batch)

    got, want = g(True), g(False)
    for n in batch:
        np.testing.assert_allclose(np.asarray(got[n]), np.asarray(want[n]), rtol=1e-13, atol=1e-15)
    # with no forward direction allowed, every gradient is the function's own
    monkeypatch.setattr(_forward, "_MAX_DIRECTIONS", 0)
    got = grads(("a", "b"), True)
    want = grads(("a", "b"), False)
    for n in ("a", "b"):
        np.testing.assert_allclose(np.asarray(got[n]), np.asarray(want[n]), rtol=1e-13, atol=1e-15)


def test_the_value_is_the_function_itself():
    # undifferentiated (and under jit), the value is build's own, bit for bit
    out, ref = forward_jacobian(build, TREE), build(TREE)
    assert all(np.array_equal(np.asarray(out[k]), np.asarray(ref[k])) for k in ref)
    out = jax.jit(lambda t: forward_jacobian(build, t))(TREE)
    assert all(np.array_equal(np.asarray(out[k]), np.asarray(ref[k])) for k in ref)
