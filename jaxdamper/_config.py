"""Explicit XLA:CPU settings for what jaxdamper runs: small loops of small operations.

Importing jaxdamper changes nothing in the process's environment. `configure_xla_cpu()` is the
one place that does, and only when called: the `jaxdamper` command calls it first thing, the test
suite's `conftest.py` and the timing experiments call it, and a library user may call it (before
the first JAX computation of the process) to get the same speed.
"""

from __future__ import annotations

import os
import warnings

__all__ = ["configure_xla_cpu", "XlaCpuSettingsWarning", "MEASURED_JAXLIB", "XLA_CPU_FLAGS"]

#: jaxlib (major, minor) versions on which the settings were measured. XLA aborts the process on
#: a flag it does not know, so on any other version the settings are not applied (unless forced).
MEASURED_JAXLIB = ((0, 10),)

#: The flags, each with the option it sets (a flag is left out when XLA_FLAGS already names
#: that option; for the second, any `xla_backend_extra_options`, which it would replace).
XLA_CPU_FLAGS = (
    ("ynn_fusion_type", "--xla_cpu_experimental_ynn_fusion_type="),
    ("xla_backend_extra_options", "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000"),
    ("xla_cpu_use_fusion_emitters", "--xla_cpu_use_fusion_emitters=false"),
)

_applied = False


class XlaCpuSettingsWarning(UserWarning):
    """`configure_xla_cpu` was called on a jaxlib whose flags it was not measured on."""


def _jaxlib_version():
    import jaxlib

    return tuple(int(v) for v in jaxlib.__version__.split(".")[:2]), jaxlib.__version__


def configure_xla_cpu(*, force: bool = False) -> bool:
    """Add three XLA:CPU settings to `XLA_FLAGS` for small loops of small operations.

    Call it before the process's first JAX computation (creating an array counts): XLA reads
    `XLA_FLAGS` once, when its backend starts, and a later call changes the variable but not
    the running backend (JAX has no public way to ask whether the backend has started, so this
    function cannot tell). `import jaxdamper` starts no computation, so

        import jaxdamper as jd
        jd.configure_xla_cpu()

    at the top of a script is early enough. The `jaxdamper` command does this itself.

    1. No YNNPACK for small reductions (`--xla_cpu_experimental_ynn_fusion_type=`). jaxlib 0.10
       routes reduce fusions to YNNPACK, whose fixed cost per call (tens of us) swamps the 5x5
       products of the exact route.
    2. While loops compiled whole
       (`--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000`).
       XLA:CPU otherwise runs each operation of a loop body as a separate "thunk" at a fixed
       cost of a fraction of a microsecond each; its small-while-loop pass compiles a loop into
       one function instead, for loops below a byte threshold, and 1e9 takes every loop.
    3. The legacy fusion emitters (`--xla_cpu_use_fusion_emitters=false`). XLA:CPU's newer
       MLIR emitters compile the exact route's many small fusions more slowly; with the legacy
       emitters XLA's compile takes 15-30% less time, and the programs run as fast or faster.

    What each changes, with the commands that measure it, is on the performance page
    (docs/performance.md, "XLA:CPU settings").

    A setting is left out when `XLA_FLAGS` already names its option (a user's own choice wins).
    Nothing is applied when the environment variable `JAXDAMPER_XLA_FLAGS` is `0`, nor on a
    jaxlib minor version the settings were not measured on (`MEASURED_JAXLIB`; XLA aborts the
    process on a flag it does not know): that case warns with `XlaCpuSettingsWarning`, and
    `force=True` applies them anyway.

    Returns whether the settings are in `XLA_FLAGS` by this call or an earlier one in this
    process (False when the opt-out, the version or the user's own flags kept them out).
    """
    global _applied
    if os.environ.get("JAXDAMPER_XLA_FLAGS", "1") == "0":
        return False
    version, full = _jaxlib_version()
    if version not in MEASURED_JAXLIB and not force:
        measured = ", ".join(f"{a}.{b}" for a, b in MEASURED_JAXLIB)
        warnings.warn(
            f"configure_xla_cpu: the XLA:CPU settings were measured on jaxlib {measured}, not {full}; "
            "left out (XLA aborts on a flag it does not know). configure_xla_cpu(force=True) applies them.",
            XlaCpuSettingsWarning,
            stacklevel=2,
        )
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    added = [flag for option, flag in XLA_CPU_FLAGS if option not in flags]
    if added:
        os.environ["XLA_FLAGS"] = " ".join([flags] + added).strip()
        _applied = True
    return _applied
