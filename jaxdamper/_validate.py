"""Input checks shared by the scene classes (construction time) and the routes (under jit)."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


def _concrete(value):
    """Return a Python float for a concrete scalar, or None for a tracer."""
    if isinstance(value, jax.core.Tracer):
        return None
    arr = np.asarray(value)
    if arr.shape != ():
        raise ValueError(f"must be a scalar, but has shape {arr.shape}")
    return float(arr)


def as_float(name: str, value) -> jax.Array:
    """Convert a parameter to a float64 scalar array, refusing float32 silently downcast."""
    if isinstance(value, jax.core.Tracer):
        if value.dtype != jnp.float64:
            raise TypeError(
                f"Argument `{name}` has dtype {value.dtype}; jaxdamper computes in float64. "
                "Enable x64 before creating arrays (import jaxdamper first)."
            )
        return value
    if isinstance(value, bool):
        raise TypeError(f"Argument `{name}` must be a real number, but is a bool.")
    try:
        arr = jnp.asarray(value, dtype=jnp.float64)
    except (TypeError, ValueError) as err:
        raise TypeError(f"Argument `{name}` must be a real number, but is {value!r}.") from err
    if arr.shape != ():
        raise ValueError(f"Argument `{name}` must be a scalar, but has shape {arr.shape}.")
    return arr


def check_range(name: str, value, lo=None, hi=None, lo_open=False, hi_open=False, unit=""):
    """Raise ValueError naming `name` and the allowed range if a concrete value is outside it.

    Tracers are skipped here; `traced_range` repeats the same check inside jit.
    """
    v = _concrete(value)
    if v is None:
        return
    if not math.isfinite(v) or not _inside(v, lo, hi, lo_open, hi_open):
        unit_s = f" (in {unit.strip()})" if unit else ""
        raise ValueError(
            f"Argument `{name}`{unit_s} must be {describe(lo, hi, lo_open, hi_open)}, but is {v!r}."
        )


def describe(lo, hi, lo_open, hi_open) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo} and finite"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {hi} and finite"
    return "finite"


def _inside(v, lo, hi, lo_open, hi_open) -> bool:
    if lo is not None and (v < lo or (lo_open and v == lo)):
        return False
    if hi is not None and (v > hi or (hi_open and v == hi)):
        return False
    return True


def traced_range(x, name, lo=None, hi=None, lo_open=False, hi_open=False):
    """The same check as `check_range`, for values only known under jit (`eqx.error_if`).

    Returns `x`; the caller must use the returned value or the check is dead code.
    """
    bad = ~jnp.isfinite(x)
    if lo is not None:
        bad = bad | ((x <= lo) if lo_open else (x < lo))
    if hi is not None:
        bad = bad | ((x >= hi) if hi_open else (x > hi))
    return eqx.error_if(x, bad, f"Argument `{name}` must be {describe(lo, hi, lo_open, hi_open)}.")
