"""Input checks shared by the scene classes (construction time), `simulate` (under jit) and the
scene-file loader. Each parameter's range is declared once, in `RANGES`."""

from __future__ import annotations

import dataclasses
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


@dataclasses.dataclass(frozen=True)
class Range:
    """An allowed interval of a parameter (every bound optional; values are always finite)."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def bounds(self) -> dict:
        """The keyword arguments of `check_range`/`traced_range` (without the unit)."""
        return dict(lo=self.lo, hi=self.hi, lo_open=self.lo_open, hi_open=self.hi_open)

    def describe(self) -> str:
        return describe(self.lo, self.hi, self.lo_open, self.hi_open)


_POS = dict(lo=0.0, lo_open=True)
_NONNEG = dict(lo=0.0)

#: Every scene parameter's allowed range, by its name (the constructors' argument, the scene
#: file's key). The constructors, `simulate`'s traced checks and `jaxdamper.io` read it here.
RANGES: dict[str, Range] = {
    # SDOF structure
    "M": Range(**_POS, unit=" kg"),
    "omega": Range(**_POS, unit=" rad/s"),
    "zeta": Range(lo=0.0, hi=1.0, hi_open=True),  # also each mode's ratio on a beam
    # impact damper
    "mu": Range(**_POS),
    "d": Range(**_NONNEG, unit=" m"),
    # contact laws
    "omega1": Range(**_POS, unit=" rad/s"),
    "zeta1": Range(**_NONNEG),
    "k1": Range(**_POS, unit=" N/m"),
    "c1": Range(**_NONNEG, unit=" N s/m"),
    "K": Range(**_POS),
    "chi": Range(**_NONNEG, unit=" s/m"),
    "n": Range(lo=1.0),
    "alpha": Range(lo=0.0, hi=1.0),
    # forcing
    "F": Range(),
    "Omega": Range(**_POS, unit=" rad/s"),
    "phase": Range(),
    "bound": Range(**_NONNEG, unit=" N"),
    "S0": Range(**_POS, unit=" N^2 s/rad"),
    "dt": Range(**_POS, unit=" s"),
    # cantilever beam, its damper and initial state
    "l": Range(**_POS, unit=" m"),
    "rho": Range(**_POS, unit=" kg/m^3"),
    "E": Range(**_POS, unit=" Pa"),
    "S": Range(**_POS, unit=" m^2"),
    "I": Range(**_POS, unit=" m^4"),
    "phi_dot": Range(),
    "hub": Range(**_NONNEG, unit=" m"),
    "m": Range(**_POS, unit=" kg"),
    "x0": Range(**_NONNEG, unit=" m"),  # and <= l, checked where l is known
    "at": Range(**_NONNEG, unit=" m"),  # and <= l
    "P": Range(),
    "tip": Range(),
    "y0": Range(),
    # initial state of an SDOF scene (v2 also on a beam)
    "x1": Range(),
    "v1": Range(),
    "x2": Range(),
    "v2": Range(),
    # the horizon
    "t1": Range(**_POS, unit=" s"),
}


def check(name: str, value, key: str | None = None):
    """`check_range` of `value` against the declared range of `key` (default: `name`)."""
    r = RANGES[key or name]
    check_range(name, value, **r.bounds(), unit=r.unit)


def traced(x, name: str, key: str | None = None):
    """`traced_range` of `x` against the declared range of `key` (default: `name`)."""
    return traced_range(x, name, **RANGES[key or name].bounds())
