"""Per-trajectory status, as diffrax reports a solve's: `RESULTS`, an `equinox.Enumeration` with
a message per value, carried by `Trajectory.result`.

A route records the first failure of a trajectory in its status and, when its `throw` is True
(the default of `simulate`), also raises it with a message that names the setting to change.
With `throw=False` a failed trajectory comes back with its status and NaN values, so that one
member of a `jax.vmap` or `jd.sweep` that fails leaves the others untouched.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp


class RESULTS(eqx.Enumeration):
    """A trajectory's status (`Trajectory.result`): `RESULTS.successful`, or the failure with its
    message (`RESULTS[result]`). Compare with `==`; `jd.sweep(..., throw=False)` reports each
    member's as a string."""

    successful = ""
    max_events_reached = (
        "Exact route: more switching events in [0, t1] than max_events. Pass Exact(max_events=...) "
        "larger, or shorten t1."
    )
    ill_conditioned = (
        "Exact route: the replay's propagation of a segment disagrees with the search's state at a "
        "switch (round-off amplified by a stiff or far-from-normal regime over a long segment)."
    )
    initial_penetration = (
        "The initial state penetrates a wall (|x2 - x1| > d/2), which the rigid-wall restitution "
        "rule cannot start from."
    )
    replay_reach = (
        "Exact route: a segment without switches is longer than the replay's tables reach; pass "
        "Exact(levels=...) larger, or shorten t1."
    )
    segment_failed = (
        "Hybrid route: a segment solve failed (step limit or divergence). Raise Hybrid(max_steps=...), "
        "loosen rtol/atol, or use an implicit solver."
    )
    max_segments_reached = (
        "Hybrid route: more segments in [0, t1] than max_segments. Pass Hybrid(max_segments=...) larger "
        "or shorten t1."
    )
    solve_failed = (
        "Smooth route: the solve failed (step limit or divergence). Raise Smooth(max_steps=...), widen "
        "eps, or use the exact or hybrid route."
    )
    eps_too_wide = (
        "Smooth route: eps exceeds max_eps_ratio of the mean penetration during contact. Lower eps, "
        "use the exact or hybrid route, or pass Smooth(max_eps_ratio=None)."
    )


def record(throw: bool, token, result, pred, code, message: str):
    """Record `code` in `result` where `pred` holds (the first failure wins) and, when `throw`,
    raise `message` there. Returns `(token, result)`."""
    result = RESULTS.where(pred & (result == RESULTS.successful), code, result)
    if throw:
        token = eqx.error_if(token, pred, message)
    return token, result


def status_strings(result) -> list[str]:
    """One string per trajectory of a (possibly batched) status, outside jit: "ok" for success,
    else the status's message."""
    import numpy as np

    ok = int(RESULTS.successful._value)
    return ["ok" if int(v) == ok else RESULTS._index_to_message[int(v)]
            for v in np.asarray(result._value).reshape(-1)]


def nan_where_failed(tree, result):
    """`tree` with every inexact array replaced by NaN where `result` is not successful."""
    failed = result != RESULTS.successful
    scale = jnp.where(failed, jnp.nan, 1.0)  # NaN in value and in every derivative
    return jax.tree.map(lambda x: x * scale if eqx.is_inexact_array(x) else x, tree)
