r"""The exact route: matrix exponentials between root-found switching times.

Each regime of a piecewise-linear scene is $\dot z = A_r z$ (see `jaxdamper._model`), so the
state after any time $s$ is $e^{A_r s} z$ with no step-size error. The route runs in two passes,
each its own module, downhill from the interface:

- `_route`: `Exact`, its arguments and checks, `prepare` (outside jit) and `run`: the search,
  the statuses it records, then the replay. `levels_for` sizes the replay's tables;
  `forms_read` tells which of its integrals a metric reads.
- `_search`: the first pass (not differentiated). A flat loop over look-ahead blocks of grid
  states that finds every switch (sign changes and grazing minima of the guards, refined by
  safeguarded Newton on Taylor polynomials), with its own batching rule under vmap. It returns
  the event buffers (`Found`).
- `_replay`: the second pass (differentiable). From the search's times it propagates each
  segment through the tables, carries the implicit-function-theorem tangent of each switching
  time, checks its states against the search's, and integrates the quadratic forms.
- `_tables`: the per-trajectory propagator and integral tables the replay reads (base-32
  digits of a segment's length, a Taylor remainder, Van Loan integrals).
- `_forward`: the tables' derivative by forward mode in the few parameters that reach them,
  whichever mode differentiates the route (`forward_jacobian`), and the jaxpr walk that tells
  which inputs a function reads (`needed_inputs`).
- `_kernels`: numerical kernels free of the model (indexing, polynomials, Newton, Hermite
  minima, matrix powers, the batching helper), unit-tested in `tests/test_exact_kernels.py`.

Speed (this machine, 2 cores, scene 1: 20 periods, 134 switches): see the README's speed
section for the committed work-precision run. What made the difference is all about XLA:CPU's
fixed cost per operation, not arithmetic: small products written as fused elementwise
reductions (`jaxdamper._linalg`); no `lax.cond` or loop inside a segment (under `vmap` a
batched cond becomes a select that broadcasts its operands, the tables included, to the whole
batch); and loops compiled whole instead of one runtime "thunk" per operation (the XLA flag
set in `jaxdamper._config.configure_xla_cpu`; `python experiments/profile_ops.py` counts 58,490 traced
events per call of scene 1's RMS objective with XLA's defaults and 456 with it), which is also
why the tables are built by a `lax.scan` over their levels.
"""

from ._replay import impacts_from_events as impacts_from_events
from ._route import FORMS as FORMS
from ._route import Exact as Exact
from ._route import forms_read as forms_read
from ._route import is_linear as is_linear
from ._route import levels_for as levels_for
from ._route import levels_for_steps as levels_for_steps
from ._route import member_steps as member_steps
