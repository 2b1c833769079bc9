"""The route abstraction: how a scene is integrated."""

from __future__ import annotations

import abc

import equinox as eqx

from .._results import nan_where_failed


class AbstractRoute(eqx.Module):
    """How a scene is integrated. Routes carry their numerics as visible fields.

    Every route has a static `throw` (default True): whether a failed solve raises, or returns
    a trajectory whose `result` names the failure and whose values are NaN (`jaxdamper._results`).
    """

    @abc.abstractmethod
    def run(self, scene, ts):
        """Simulate `scene` and return a `Trajectory` saved at `ts`."""

    @abc.abstractmethod
    def supports(self, scene) -> str | None:
        """None if the route can integrate `scene` exactly, else the reason it cannot."""

    def finish(self, traj, result):
        """`traj` with its status; where it failed (only reached with `throw=False`), every value
        but the save times is NaN."""
        traj = eqx.tree_at(lambda t: t.result, traj, result)
        if self.throw:
            return traj
        return eqx.tree_at(lambda t: t.ts, nan_where_failed(traj, result), traj.ts)

    def prepare(self, scene) -> "AbstractRoute":
        """The route set up for `scene`, outside jit where the scene's values are concrete
        (`simulate` and `periodic` call it once, before compiling). By default the route itself."""
        return self
