"""The exact route's numerical kernels, each against an independent computation: the indexing
helpers, the polynomial and Hermite kernels of the search, its safeguarded Newton and its root
finder in one grid interval (`_refine`), the guards' values with one piece or two, matrix
powers and Taylor tables, and the replay's tables against scipy's matrix exponential and a
quadrature of the exact solution. (`_any_member` and `_reads_any` are tested in
test_status.py; the whole route against scipy and closed forms in test_exact.py.)"""

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxdamper as jd
from jaxdamper._model import FREE, LEFT, RIGHT, linear_model
from jaxdamper._routes.exact._kernels import (
    _derivative_rows,
    _hermite_coeffs,
    _hermite_dip,
    _materialized,
    _monomials,
    _newton_bracket,
    _poly3,
    _poly_eval,
    _powers,
    _put,
    _take,
    _taylor_table,
)
from jaxdamper._routes.exact._search import (
    _CROSSING,
    _EXCURSION,
    _GRAZE,
    _LEAVING,
    _grid_steps,
    _guard_at,
    _guard_values,
    _refine,
)
from jaxdamper._routes.exact._tables import _K_REPLAY, _digits, _replay_tables, _segment

RNG = np.random.default_rng(20261217)
_P = np.polynomial.polynomial


def test_take_and_put_match_numpy_indexing():
    """`_take(x, i, j)` is `x[i, j]` and `_put(x, i, v)` is `x.at[i].set(v)`, with concrete and
    traced indices and under vmap (bitwise: both only move values)."""
    x = RNG.normal(size=(3, 4, 5))
    for i, j in [(0, 0), (2, 3), (1, 2)]:
        assert np.array_equal(_take(x, i, j), x[i, j])
        assert np.array_equal(jax.jit(lambda x, i, j: _take(x, i, j))(x, i, j), x[i, j])
        assert np.array_equal(_take(x, i), x[i])
    v = RNG.normal(size=(4, 5))
    want = x.copy()
    want[1] = v
    assert np.array_equal(jax.jit(_put)(x, 1, v), want)
    idx = jnp.asarray([2, 0, 1])
    assert np.array_equal(jax.vmap(lambda i: _take(x, i, 3))(idx), x[np.asarray(idx), 3])


def test_materialized_is_the_tree_where_pred_and_zeros_where_not():
    """`_materialized(tree, pred)`: the tree itself where pred holds and zeros where not, under
    jit and under vmap with a batched pred (bitwise: it only moves values)."""
    tree = (RNG.normal(size=(6, 2)), np.asarray(3), np.asarray([True, False]))
    f = jax.jit(_materialized)
    for pred in (True, False):
        got = f(tree, jnp.asarray(pred))
        for g, x in zip(got, tree):
            assert g.dtype == jnp.asarray(x).dtype
            assert np.array_equal(g, x if pred else np.zeros_like(x))
    xs = RNG.normal(size=(4, 3))
    preds = jnp.asarray([True, False, True, False])
    got = jax.vmap(_materialized)(xs, preds)
    assert np.array_equal(got, np.where(np.asarray(preds)[:, None], xs, 0.0))


@pytest.mark.parametrize("shape", [(), (8,), (2, 3)])
def test_monomials_are_the_powers_for_any_shape(shape):
    """`_monomials(s, 12)` is [1, s, ..., s^12] along a new last axis, for a scalar s and for
    arrays (the replay's Gauss-Legendre nodes are (8,)): each power is at most log2(12) + 1 = 5
    roundings away from numpy's, so 8 eps relative (ulps of s^k for |s| < 2)."""
    s = RNG.uniform(-2.0, 2.0, size=shape)
    got = np.asarray(_monomials(jnp.asarray(s), 12))
    want = np.asarray(s)[..., None] ** np.arange(13)
    assert got.shape == shape + (13,)
    assert np.all(np.abs(got - want) <= 8 * np.finfo(float).eps * np.abs(want))


def test_poly3_gives_values_and_three_derivatives():
    """`_poly3` (a contraction with the monomials) against numpy's polynomial derivatives, for a batch of degree-12
    polynomials at points inside [0, 1]: agreement to round-off of the sums (|coefficients| ~ 1,
    so 1e-13 absolute is ~500 eps)."""
    C = RNG.normal(size=(2, 3, 13))
    s = 0.37
    got = _poly3(jnp.asarray(C), s)
    for k, g in enumerate(got):
        want = np.array([[_P.polyval(s, _P.polyder(c, k) if k else c) for c in row] for row in C])
        assert np.max(np.abs(np.asarray(g) - want)) < 1e-13 * max(1.0, np.max(np.abs(want)))


@pytest.mark.parametrize("s_shape", [(), (8, 1)])
def test_poly_eval_and_its_derivatives_match_numpy(s_shape):
    """`_poly_eval(U, s)` (Horner's rule, with a custom derivative through the monomials) for
    degree-12 rows U (13, 5) at a scalar s and at the replay's (8, 1) Gauss-Legendre layout:
    its value, its forward derivative in U and s, and its reverse-mode gradient against numpy's
    polynomials. |U| ~ 1 and |s| < 1, so each sum of 13 terms errs by a few ulp of
    sum_j |U_j| |s|^j < 13: 1e-13 absolute is ~40 eps of that bound."""
    U = RNG.normal(size=(13, 5))
    s = RNG.uniform(-1.0, 1.0, size=s_shape)
    dU = RNG.normal(size=U.shape)
    ds = RNG.normal(size=s_shape)
    val = lambda U, s: np.stack([_P.polyval(np.asarray(s), U[:, i]) for i in range(5)], axis=-1)  # noqa: E731
    der = lambda U, s: np.stack([_P.polyval(np.asarray(s), _P.polyder(U[:, i])) for i in range(5)], axis=-1)  # noqa: E731
    sv, dsv = (s[..., 0], ds[..., 0:1]) if s_shape else (s, ds)  # the nodes (8,), their tangents (8, 1)
    want = val(U, sv)  # (5,) or (8, 5)
    got = np.asarray(_poly_eval(jnp.asarray(U), jnp.asarray(s)))
    assert got.shape == want.shape
    assert np.max(np.abs(got - want)) < 1e-13
    out, tan = jax.jvp(_poly_eval, (jnp.asarray(U), jnp.asarray(s)), (jnp.asarray(dU), jnp.asarray(ds)))
    want_tan = val(dU, sv) + dsv * der(U, sv)
    assert np.max(np.abs(np.asarray(out) - want)) < 1e-13
    assert np.max(np.abs(np.asarray(tan) - want_tan)) < 1e-12  # |p'| sums 12 j|U_j| terms
    # reverse mode: the gradient of a weighted sum is the transpose of the same derivative
    # (gU sums at most 8 products |w s^j| < 4 per entry, gs the derivative's 12 terms: 1e-12
    # absolute, as for the tangent)
    w = RNG.normal(size=want.shape)
    gU, gs = jax.grad(lambda U, s: jnp.sum(w * _poly_eval(U, s)), argnums=(0, 1))(jnp.asarray(U), jnp.asarray(s))
    powers = np.asarray(sv)[..., None] ** np.arange(13)  # s.shape + (13,)
    want_gU = powers.reshape(-1, 13).T @ w.reshape(-1, 5)
    want_gs = np.sum(w * der(U, sv), axis=-1)
    assert np.max(np.abs(np.asarray(gU) - want_gU)) < 1e-12
    assert np.max(np.abs(np.asarray(gs).reshape(np.shape(want_gs)) - want_gs)) < 1e-12


@pytest.mark.parametrize("case", ["interior", "quadratic", "downward", "steep-left", "steep-right", "dip-below"])
def test_hermite_dip_is_the_cubics_minimum(case):
    """The cubic Hermite interpolant of (a, da), (b, db) over [0, h] takes those end values and
    slopes, and where da < 0 < db (the only intervals the search's graze test reads)
    `_hermite_dip` is its minimum over [0, h]: against the cubic at its ends and at numpy's
    roots of its derivative in [0, h], for either sign of the cubic term, none, and slopes
    10^6 apart. To round-off of the terms' size, 1e-14 of |a| + |b| + |da| h + |db| h."""
    h = 0.2
    a, b, da, db = {
        "interior": (1.0, 0.8, -5.0, 4.0),
        "quadratic": (0.5, 0.5, -2.0, 2.0),  # symmetric: c3 = 0
        "downward": (0.5, 1.0, -1.0, 1.0),  # c3 < 0
        "steep-left": (1.0, 0.3, -1e3, 1e-3),
        "steep-right": (0.3, 1.0, -1e-3, 1e3),
        "dip-below": (0.01, 0.02, -1.0, 1.0),  # the minimum below zero: a grazing contact
    }[case]
    c2, c3 = (float(c) for c in _hermite_coeffs(a, b, da, db, h))
    p = lambda s: a + da * s + c2 * s**2 + c3 * s**3  # noqa: E731
    dp = lambda s: da + 2 * c2 * s + 3 * c3 * s**2  # noqa: E731
    scale = abs(a) + abs(b) + abs(da) * h + abs(db) * h
    assert abs(p(h) - b) < 1e-14 * scale and abs(dp(h) - db) < 1e-13 * scale / h
    crit = [r.real for r in np.roots([3 * c3, 2 * c2, da]) if abs(r.imag) < 1e-12 and 0 <= r.real <= h]
    want = min([p(0.0), p(h)] + [p(r) for r in crit])
    assert len(crit) >= 1  # da < 0 < db: an interior minimum
    assert abs(float(_hermite_dip(a, b, da, db, h)) - want) < 1e-14 * scale
    # the cases cover what they are named for
    assert {"interior": c3 > 0, "quadratic": c3 == 0.0, "downward": c3 < 0, "dip-below": want < 0}.get(case, True)


def test_newton_bracket_converges_and_falls_back_to_bisection():
    """The safeguarded Newton of the search: the root of cos(s) - 0.3 in [0, 2] to its tolerance
    (from a start at either end); for atan(10 (s - 0.7)), where Newton's steps from far out
    overshoot the bracket, the bisection fallback still converges; and an inactive call returns
    its start without iterating."""

    def f(s):
        return jnp.cos(s) - 0.3, -jnp.sin(s), -jnp.cos(s)

    tol = 1e-12
    root = math.acos(0.3)
    for s0 in (0.0, 2.0, 0.5):
        s = float(_newton_bracket(f, 0.0, 2.0, 1.0, s0, tol, jnp.asarray(True)))
        assert abs(s - root) <= 2 * tol

    def g(s):
        u = 10.0 * (s - 0.7)
        return jnp.arctan(u), 10.0 / (1 + u**2), -200.0 * u / (1 + u**2) ** 2

    s = float(_newton_bracket(g, 0.0, 5.0, -1.0, 4.9, tol, jnp.asarray(True)))
    assert abs(s - 0.7) <= 2 * tol
    assert float(_newton_bracket(f, 0.0, 2.0, 1.0, 0.5, tol, jnp.asarray(False))) == 0.5


@pytest.mark.parametrize("K", [1, 5, 8, 32])
def test_powers_match_repeated_products(K):
    """`_powers(M, K)` = [M^0, ..., M^K] by doubling, for a batch of matrices, against numpy's
    matrix_power (|M| ~ 0.3, so the products stay O(1): round-off of K products, 1e-14)."""
    M = 0.3 * RNG.normal(size=(2, 4, 4))
    got = np.asarray(_powers(jnp.asarray(M), K))
    assert got.shape == (2, K + 1, 4, 4)
    for b in range(2):
        for k in range(K + 1):
            assert np.max(np.abs(got[b, k] - np.linalg.matrix_power(M[b], k))) < 1e-14


def test_taylor_polynomial_is_the_exponential_over_a_grid_interval():
    """The search's state within a grid interval, `_poly_eval(TP z, s)` with TP = [A^j/j!]_{j<=12},
    against scipy's expm: at |A| s up to 2 pi/32 (one grid step) the series' remainder is
    (2 pi/32)^13/13! ~ 1e-19, so the two agree to round-off (1e-15 relative)."""
    A = RNG.normal(size=(4, 4))
    A *= 1.0 / np.linalg.norm(A, 2)
    z = RNG.normal(size=4)
    TP = _taylor_table(jnp.asarray(A))
    for s in (0.0, 0.05, 2 * math.pi / 32):
        got = np.asarray(_poly_eval(TP @ z, s))
        want = scipy.linalg.expm(A * s) @ z
        assert np.max(np.abs(got - want)) < 1e-15 * np.max(np.abs(want)) + 1e-16


@pytest.fixture(scope="module", params=[False, True], ids=["per-form", "stacked"])
def tables(request):
    """Scene 1's replay tables with three levels, each form its own group (x1^2's remainder
    integrated as a rank-one form, `_tables._RANK_ONE`) or the six stacked (through the state
    at the Gauss-Legendre nodes)."""
    scene = jd.io.reference_scene()
    model = linear_model(scene)
    h = _grid_steps(model, scene, 32)
    return model, _replay_tables(model, h, levels=3, stacked=request.param)


def test_digits_spell_the_segments_steps(tables):
    """A segment's base-32 digits give back its whole steps; past 32^levels steps the tables
    do not reach and say so."""
    model, tb = tables
    h = float(tb.h[RIGHT])
    for n in (0, 1, 31, 32, 1000, 32**3 - 1):
        digits, n_steps, ok = _digits(tb, RIGHT, (n + 0.25) * h)
        assert int(n_steps) == n and bool(ok)
        assert sum(int(d) * _K_REPLAY**lvl for lvl, d in enumerate(np.asarray(digits))) == n
    assert not bool(_digits(tb, RIGHT, (32**3 + 0.5) * h)[2])


@pytest.mark.parametrize("regime", [FREE, RIGHT])
@pytest.mark.parametrize("steps", [0.4, 37.6, 1500.3])
def test_segment_propagates_and_integrates_exactly(tables, regime, steps):
    """A segment through the tables (one to three levels of entries and a Taylor remainder)
    against scipy's expm for the state, and its integral of x1^2 against 8-point Gauss-Legendre
    on quarter steps of the exact solution (degree 15 on 1/128 of a period: its error is below
    1e-20). Both agree to the round-off of up to 10^3 small products: measured at most 6e-13
    relative for the state (a contact decayed over 47 of its periods) and 4e-14 for the
    integral; the bounds are 1e-11 and 1e-12."""
    model, tb = tables
    A = np.asarray(model.A[regime])
    h = float(tb.h[regime])
    tau = steps * h
    z = np.asarray(model.z0).copy()  # (x1, v1, x2, v2, and the constant state that carries d/2)
    z[:4] = [0.03, -0.2, 0.01, 0.4]
    zs, ints, ok = _segment(tb, regime, jnp.asarray(z), tau)
    assert bool(ok)
    want = scipy.linalg.expm(A * tau) @ z
    assert np.max(np.abs(np.asarray(zs) - want)) < 1e-11 * np.max(np.abs(want))

    n_sub = int(np.ceil(4 * steps))
    dt = tau / n_sub
    x, w = np.polynomial.legendre.leggauss(8)
    nodes = 0.5 * dt * (1 + x)
    E_nodes = np.stack([scipy.linalg.expm(A * t) for t in nodes])  # (8, n, n)
    step = scipy.linalg.expm(A * dt)
    c = np.asarray(model.c_x1)
    total, zc = 0.0, z.copy()
    for _ in range(n_sub):
        x1 = (E_nodes @ zc) @ c
        total += 0.5 * dt * np.sum(w * x1**2)
        zc = step @ zc
    assert abs(float(ints["x1sq"]) - total) < 1e-12 * total



_REFINE_CASES = [
    # a > 0 >= b: the root of 0.5 - s
    ("crossing", _CROSSING, [[0.5, -1.0]], 0.5, 0),
    # positive at both ends, an interior minimum below zero: (s - 0.5)^2 - 0.01 enters at 0.4
    ("graze", _GRAZE, [[0.24, -1.0, 1.0]], 0.4, 0),
    # the same minimum above zero: no switch
    ("graze-miss", _GRAZE, [[0.26, -1.0, 1.0]], math.inf, 0),
    # from a switch at -0.12, up through zero to 0.04 at 0.4 and back down: leaves at 0.6
    ("excursion", _EXCURSION, [[-0.12, 0.8, -1.0]], 0.6, 0),
    # the same excursion staying below zero: leaves at once
    ("excursion-below", _EXCURSION, [[-0.17, 0.8, -1.0]], 0.0, 0),
    ("leaving", _LEAVING, [[-0.1, -1.0]], 0.0, 0),
    # the guard is the smaller piece: 0.8 - s against 0.3 - 0.5 s (smaller from s = 0): the
    # second's root, at 0.6
    ("second-piece", _CROSSING, [[0.8, -1.0], [0.3, -0.5]], 0.6, 1),
]


# sign -1 on the lone pieces (with two, the guard would be the larger of the negated pieces)
@pytest.mark.parametrize("case, kind, pieces, want, piece, sign",
                         [c + (1.0,) for c in _REFINE_CASES] + [c + (-1.0,) for c in _REFINE_CASES if len(c[2]) == 1])
def test_refine_finds_each_kind_of_switch(case, kind, pieces, want, piece, sign):
    """`_refine`, the search's root finder in one grid interval, on guards whose switching
    times are known in closed form: every kind of flag (a crossing, a grazing minimum below and
    above zero, an excursion from a switch that does or does not rise above zero, leaving at
    once), the smaller of two pieces, and a guard stored negated (sign -1: the guard is -1 times
    the smaller stored piece). To the search's tolerance, 1e-12 of the interval."""
    h = 1.0
    C = np.zeros((2, 13))
    C[1, 0] = 1e3  # a lone piece's partner: never the smaller stored piece
    for i, c in enumerate(pieces):
        C[i] = 0.0
        C[i, : len(c)] = np.asarray(c) * sign  # stored so that sign * piece is the guard

    def guard(s):  # the smaller piece at s: its value and rate
        c = np.asarray(min(pieces, key=lambda c: _P.polyval(s, np.asarray(c))))
        return _P.polyval(s, c), _P.polyval(s, _P.polyder(c))

    (a, da), (b, db) = guard(0.0), guard(h)
    root, got_piece = _refine(sign, jnp.asarray(C), h, a, b, da, db, jnp.asarray(kind))
    if math.isinf(want):
        assert math.isinf(float(root))
    else:
        assert abs(float(root) - want) <= 1e-12 * h
        assert int(got_piece) == piece


def test_guards_take_one_piece_where_the_two_coincide():
    """Where a guard's two pieces coincide (the unclamped laws: `LinearModel.clamped` is False)
    the search evaluates one: `_guard_values` on a block's states and `_guard_at` on a guard's
    polynomials give bitwise the same values, rates and piece (0) from one piece as from the two
    identical ones. With distinct pieces the guard is the smaller, and its piece is named."""
    one = RNG.normal(size=(2, 1, 3, 5))
    Z = RNG.normal(size=(9, 5))
    sign = jnp.asarray([-1.0, 1.0])
    a = _guard_values(jnp.asarray(one), sign, jnp.asarray(Z))
    b = _guard_values(jnp.asarray(np.concatenate([one, one], axis=1)), sign, jnp.asarray(Z))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    C = RNG.normal(size=(1, 13))
    for s in (0.0, 0.07):
        a = _guard_at(-1.0, s, _derivative_rows(jnp.asarray(C), 4))
        b = _guard_at(-1.0, s, _derivative_rows(jnp.asarray(np.concatenate([C, C])), 4))
        assert all(np.array_equal(x, y) for x, y in zip(a, b)) and int(a[4]) == 0
    C2 = np.zeros((2, 13))
    C2[0, :2] = [1.0, 1.0]  # 1 + s
    C2[1, :2] = [0.5, 2.0]  # 0.5 + 2 s: the smaller until s = 0.5
    for s, value, piece in ((0.1, 0.7, 1), (0.9, 1.9, 0)):
        got = _guard_at(1.0, s, _derivative_rows(jnp.asarray(C2), 4))
        assert abs(float(got[0]) - value) < 1e-15 and int(got[4]) == piece


def test_search_reads_the_replay_tables_as_its_own_grid():
    """At the default grid (n_grid = 32, the replay's step) `Exact.run` hands the search the
    replay tables' first level and Taylor tables instead of its own propagators: the same
    computation (`expm` at `_STEP_SQUARINGS` of the same steps, `_powers`, `_taylor_table`),
    so the switches it finds are bit for bit the ones it finds computing them itself (scene 1
    over 5 periods, 21 contacts)."""
    from jaxdamper._routes.exact._search import search

    scene = jd.io.reference_scene(t1=5.0)
    model = linear_model(scene)
    tb = _replay_tables(model, _grid_steps(model, scene, 32), levels=4)
    kw = dict(n_grid=32, block=8, events=64, graze_margin=1e-2)
    own = search(model, scene, scene.t1, **kw)
    shared = search(model, scene, scene.t1, grid=(tb.P[0, :, :9], tb.TP), **kw)
    assert int(own.n_events) == 42 and not bool(own.overflow)
    for a, b in zip(own, shared):
        np.testing.assert_array_equal(np.asarray(b), np.asarray(a))


def test_contact_blocks_change_the_switches_at_round_off_only():
    """A lone trajectory's search scans `contact_block` grid points at once in a contact regime
    (24 by default, against `block` = 8 in free flight): the grid states are the same
    propagators' products, so the switches agree with a search whose contact blocks are 8
    points long to the round-off that the scene's conditioning carries (scene 1 over 5
    periods, 42 switches: measured 1.6e-13 s; the bound is 1e-9 s, the grid states' round-off
    amplified over the sequence), and the replay tables' first level as the grid (up to 32
    points) gives bit for bit what the search's own propagators give (beyond 32 points, 40
    here, the search builds its own)."""
    from jaxdamper._routes.exact._search import search

    scene = jd.io.reference_scene(t1=5.0)
    model = linear_model(scene)
    tb = _replay_tables(model, _grid_steps(model, scene, 32), levels=4)
    kw = dict(n_grid=32, block=8, events=64, graze_margin=1e-2)
    short = search(model, scene, scene.t1, contact_block=8, **kw)
    for cb in (24, 40):
        own = search(model, scene, scene.t1, contact_block=cb, **kw)
        assert int(own.n_events) == int(short.n_events) == 42 and not bool(own.overflow)
        np.testing.assert_array_equal(np.asarray(own.Gd), np.asarray(short.Gd))
        np.testing.assert_allclose(np.asarray(own.T)[:42], np.asarray(short.T)[:42], rtol=0, atol=1e-9)
        if cb <= 32:
            shared = search(model, scene, scene.t1, contact_block=cb, grid=(tb.P[0, :, :cb + 1], tb.TP), **kw)
            for a, b in zip(own, shared):
                np.testing.assert_array_equal(np.asarray(b), np.asarray(a))


@pytest.mark.parametrize("scene_file", ["reference.json", "reference_clamped.json"])
def test_contact_scan_of_guard_0_alone_is_the_scan_of_both(scene_file):
    """In a contact regime guard 1 is never valid, so a lone trajectory's search scans guard 0
    alone there (`_scan_block(..., guards=1)`): the block's verdict, its first flagged interval
    (guard 0's values and both flags; guard 1's values are read only where it is flagged) and
    its end are bit for bit those of the scan of both guards, from contact states that leave
    within the block and that stay (both walls; one guard piece and, clamped, two; at a switch
    and not)."""
    from jaxdamper._routes.exact._search import _scan_block, _search_consts

    scene = jd.io.load_scene(Path(__file__).parents[1] / "experiments" / "scenes" / scene_file)
    model = linear_model(scene)
    consts = _search_consts(model, scene, scene.t1, n_grid=32, block=8)
    scan = jax.jit(_scan_block, static_argnames=("graze_margin", "guards"))
    h = float(model.z0[4])  # the constant state: half the clearance
    rng = np.random.default_rng(7)
    found_any = stayed_any = False
    for r, s in ((RIGHT, 1.0), (LEFT, -1.0)):
        for _ in range(12):
            z = np.asarray(model.z0).copy()
            z[0], z[1] = rng.normal(0.0, 0.5 * h), rng.normal(0.0, 1.0)
            z[2] = z[0] + s * h * (1.0 + rng.uniform(0.0, 1e-2))  # penetrating by up to 1%
            z[3] = z[1] + s * rng.normal(0.0, 0.5)  # entering or leaving
            first = bool(rng.integers(2))
            both = scan(consts, r, 0.1, jnp.asarray(z), first, graze_margin=1e-2, guards=2)
            one = scan(consts, r, 0.1, jnp.asarray(z), first, graze_margin=1e-2, guards=1)
            (f2, iv2, t2, z2), (f1, iv1, t1, z1) = both, one
            for x, y in [(f2, f1), (t2, t1), (z2, z1), (iv2.flag, iv1.flag)] + [
                    (getattr(iv2, k), getattr(iv1, k)) for k in ("z", "t", "t_end", "z_end")] + [
                    (getattr(iv2, k)[0], getattr(iv1, k)[0]) for k in ("a", "b", "da", "db", "kind")]:
                np.testing.assert_array_equal(np.asarray(y), np.asarray(x))
            assert not bool(iv2.flag[1])
            found_any |= bool(both[0])
            stayed_any |= not bool(both[0])
    assert found_any and stayed_any  # the states cover both outcomes


def test_short_chunks_give_the_values_of_every_level():
    """The replay's chunks whose segments all fit the tables' first level skip the higher
    levels when it is evaluated, and are differentiated through every level
    (`_replay._chunks`): the same values either way, the skipped entries being the identity
    and zero. Compared here as a jitted trajectory against the primal of its jvp in d (the
    rule's path), on scene 1 at d = 0.6 over 10 s, where one chunk of four holds segments
    beyond the first level (32 grid steps), so both kinds of chunk run. The two programs are
    compiled apart, and their fusions may round differently (a trajectory's states 1 ulp apart
    at the suite's compile setting, measured; bit for bit with XLA's optimisations); the bound,
    1e-12 relative, is that round-off carried through the trajectory's 30 switches. A level
    left out where a segment needs it propagates and integrates that segment from the wrong
    entry: made to skip the long chunk's levels, the route raised (its state at the switch
    disagrees with the search's), and without that check the RMS would move by O(1e-3)."""
    from jaxdamper._routes.exact._search import search

    sc = jd.io.reference_scene(t1=10.0)
    wide = jd.set_params(sc, {"d": 0.6})
    model = linear_model(wide)
    found = search(model, wide, wide.t1, n_grid=32, block=8, events=64, graze_margin=1e-2)
    n = int(found.n_events)
    T, G = np.asarray(found.T)[:n], np.asarray(found.Gd)[:n]
    h, target = np.asarray(_grid_steps(model, wide, 32)), np.asarray(model.target)
    r, steps = int(found.r0), []
    for j in range(n):
        steps.append((T[j] - (T[j - 1] if j else 0.0)) / h[r])
        r = target[r, G[j]]
    long_chunks = {j // 8 for j in np.nonzero(np.asarray(steps) >= 32)[0]}
    assert 0 < len(long_chunks) < -(-n // 8)  # some chunks need the higher levels, some do not

    # the RMS: the replay's integrals over every segment (its states at the switches are the
    # search's values, so only the integrals would show a level left out)
    rms = jd.objective_fn(sc, "rms", jd.Exact().prepare(wide))
    d = jnp.asarray(0.6)
    plain = jax.jit(lambda d: rms({"d": d}))(d)
    primal, _ = jax.jit(lambda d: jax.jvp(lambda d: rms({"d": d}), (d,), (jnp.ones(()),)))(d)
    np.testing.assert_allclose(float(plain), float(primal), rtol=1e-12, atol=0)
