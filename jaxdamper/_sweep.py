"""Parameter sweeps sharded over every local device (`jax.sharding`)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ._results import status_strings

try:  # jax >= 0.7
    from jax import shard_map as _jax_shard_map

    def _shard_map(f, *, mesh, in_specs, out_specs):
        return _jax_shard_map(f, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)
except ImportError:  # older jax
    from jax.experimental.shard_map import shard_map as _exp_shard_map

    def _shard_map(f, *, mesh, in_specs, out_specs):
        return _exp_shard_map(f, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_rep=False)


@functools.lru_cache(maxsize=32)
def _compiled(fn, grad, devices, vectorize):
    """One jitted, sharded program per (fn, grad, devices, vectorize): a fresh `jax.jit` at
    every call would trace and compile again every time (a 1000-clearance sweep: 12 s a call
    instead of 5). Its arguments are the members' parameters (sharded) and the parameters
    shared by every member (replicated; see `sweep`)."""
    mesh = Mesh(np.asarray(devices), ("batch",))
    spec = PartitionSpec("batch")
    vg = jax.value_and_grad(fn, has_aux=isinstance(fn, _StatusFn)) if grad else fn

    def per_device(batch, shared):
        inner = lambda p: vg({**p, **shared})  # noqa: E731 (the gradient includes the shared names)
        if vectorize is None:
            return jax.vmap(inner)(batch)
        # (1: no batch_size, which would vmap each member alone; a lone call compiles its branches)
        return jax.lax.map(inner, batch, batch_size=None if vectorize == 1 else vectorize)

    # shard_map, not a sharded jit of the vmap: each device runs its own members, its while
    # loops (the exact route's event search) to its own end, with no collective per iteration
    local = _shard_map(per_device, mesh=mesh, in_specs=(spec, PartitionSpec()), out_specs=spec)
    return jax.jit(local, out_shardings=NamedSharding(mesh, spec))


def _shared_names(arrays):
    """The parameters whose value is the same for every member (all but one where every one
    is): `sweep` passes them once, as values shared by the members, not once per member, so
    that what depends on them alone is computed once (XLA hoists it out of the members' loop)."""
    same = [name for name, a in arrays.items() if np.all(a == a[0])]
    if len(same) == len(arrays):
        same = same[1:]
    return tuple(same)


def _in_order(x, index):
    """`x[index]` for a sweep's result `x` sharded over several devices: on the host where this
    process holds all of it (see `sweep`), else (several hosts) as a jax gather."""
    if getattr(x, "is_fully_addressable", True):
        return jnp.asarray(np.asarray(x)[index])
    return x[index]


def _default_vectorize(devices):
    """Members evaluated at once on a device (see `sweep`): one at a time on CPUs, all at once
    elsewhere."""
    return 1 if all(d.platform == "cpu" for d in devices) else None


def sweep(fn, params: dict, *, grad: bool = False, devices=None, throw: bool = True, chunk: int | None = None,
          progress: bool = False, vectorize: int | None | str = "auto"):
    """Evaluate `fn` (a function of a dict of scalars, e.g. from `objective_fn`) over a batch:
    `params` maps names to 1-d arrays of equal length. The batch is split over `devices`
    (default `jax.devices()`: every device of every process once `jax.distributed` is
    initialised) by a one-axis `Mesh`, padded to a multiple of the device count, and evaluated
    in one jitted program (see `vectorize`); with `grad=True` it returns `(values, gradients)`.
    The members are dealt to the devices in turn (member i to device i mod k), so that work
    that varies along the sweep is shared evenly; the results come back in the members' order.
    A parameter with the same value for every member is passed once, replicated, and what
    depends on it alone is computed once for the whole batch (scene 1's value and gradient in
    (d, zeta1, x20) over 400 clearances at one zeta1 and x20: the exact route's tables and
    their Jacobian; performance page, item 15); its gradient still comes back per member.
    An `fn` from `objective_fn` is first sized to the members' values (`fn.for_sweep`: the
    exact route's table levels, which it cannot read from traced parameters; item 18).

    With `throw=False` (for an `fn` from `objective_fn`, which carries `fn.with_status`) a member
    whose solve fails does not abort the batch: its value (and gradient) is NaN, and the call
    returns `(out, status)` with `out` as above and `status` one string per member, "ok" for
    success, else the failure's message (`jaxdamper.RESULTS`).

    `chunk`: evaluate at most this many members at a time (every chunk padded to the same size,
    so one compilation), which bounds memory for a large sweep; `progress` draws a progress bar
    over the chunks on stderr.

    `vectorize`: how many of a device's members run at once, as a vmap. None: all of them (one
    vmap per device); an integer b: b at a time in a loop (`jax.lax.map`; 1 runs each member as
    a lone call compiles, with the branches a batch cannot take). The default, "auto", is 1 on
    CPUs and None elsewhere: on a CPU a batch of event-driven trajectories runs at the pace of
    its slowest member and pays for selects a lone call skips (scene 1, 200 members with
    (d, zeta1, x20) varied, one process: value and gradient 165/s batched against 401/s one at a
    time, the forward pass 763/s against 1462/s), while a GPU needs the batch's width.

    The same call runs on one CPU, on several GPUs, or on several hosts: only the mesh grows
    (on CPU, `XLA_FLAGS=--xla_force_host_platform_device_count=N` splits the cores into N
    devices)."""
    arrays = {k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in params.items()}
    n = {a.shape[0] for a in arrays.values()}
    if len(n) != 1:
        raise ValueError(f"Every swept parameter needs the same number of values, but they have {sorted(n)}.")
    (n,) = n
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise ValueError(f"Argument `chunk` must be None or an integer >= 1, but is {chunk!r}.")
    devices = jax.devices() if devices is None else list(devices)
    if vectorize == "auto":
        vectorize = _default_vectorize(devices)
    elif vectorize is not None and (isinstance(vectorize, bool) or not isinstance(vectorize, int) or vectorize < 1):
        raise ValueError(f"Argument `vectorize` must be \"auto\", None or an integer >= 1, but is {vectorize!r}.")
    sized = getattr(fn, "for_sweep", None)
    if sized is not None:  # an objective_fn: its route's tables sized to the members' values
        fn = sized(arrays)
    if not throw:
        status_fn = getattr(fn, "with_status", None)
        if status_fn is None:
            raise ValueError("Argument `throw=False` needs an `fn` from jd.objective_fn (which carries "
                             "`fn.with_status`), to know each member's status.")
        fn = _StatusFn(status_fn)
    mesh = Mesh(np.asarray(devices), ("batch",))
    k = len(devices)
    size = n if chunk is None else min(chunk, n)
    size += (-size) % k  # every chunk a multiple of the device count
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    compiled = _compiled(fn, grad, tuple(devices), vectorize)
    names = _shared_names(arrays)
    shared = {name: jnp.asarray(arrays[name][0]) for name in names}
    arrays = {name: a for name, a in arrays.items() if name not in names}
    starts = range(0, n, size)
    bar = None
    if progress and len(starts) > 1:
        from tqdm.auto import tqdm

        bar = tqdm(total=n, desc="sweep", unit="member", leave=False)
    # members are dealt to the devices in turn (device j gets members j, j + k, ...), not in
    # contiguous blocks: a sweep's work often varies smoothly along it (scene 1's switches fall
    # from 180 to 112 a member over [0.5 d, 1.5 d]), and contiguous halves left one of two
    # devices a third more work than the other
    deal = np.arange(size).reshape(size // k, k).T.reshape(-1)  # position -> member
    undeal = np.argsort(deal)
    parts = []
    for s0 in starts:
        piece = {name: a[s0:s0 + size] for name, a in arrays.items()}
        m = next(iter(piece.values())).shape[0]
        batch = {name: jax.device_put(jnp.asarray(np.concatenate([a, np.repeat(a[-1:], size - m)])[deal]), sharding)
                 for name, a in piece.items()}
        out = compiled(batch, shared)
        sweep.last_sharding = jax.tree_util.tree_leaves(out)[0].sharding  # for tests and the curious
        # (over several devices, back in the members' order on the host: a gather of a sharded
        # array is a program with a cross-device all-reduce, which XLA:CPU's in-process
        # communicator timed out on behind the next chunks, aborting a 10^5-member sweep)
        parts.append(jax.tree_util.tree_map(lambda x, m=m: _in_order(x, undeal[:m]) if k > 1 else x[:m], out))
        if bar is not None:
            bar.update(m)
    if bar is not None:
        bar.close()
    out = parts[0] if len(parts) == 1 else jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *parts)
    if throw:
        return out
    if grad:
        (value, result), gradient = out
        return (value, gradient), status_strings(result)
    value, result = out
    return value, status_strings(result)


class _StatusFn:
    """`fn.with_status` as a hashable callable for `_compiled`'s cache, with the status as
    auxiliary output under `grad=True` (value_and_grad's `has_aux`)."""

    def __init__(self, fn):
        self.fn = fn

    def __hash__(self):
        return hash(self.fn)

    def __eq__(self, other):
        return isinstance(other, _StatusFn) and other.fn is self.fn

    def __call__(self, params):
        return self.fn(params)
