"""Preload branch tracking of the controller: which local minimum of a multi-minimum objective it
commands, and the planned transition to another one.

With pose and load fixed the configuration is a function of the internal preload s [N] along the
kernel direction n of J†ᵀ (vsm_control.model.quasistatic.preload); the 'weighted_fit' and
'min_energy' objectives can have a local minimum on each side of s = 0 (InverseResult.preload_minima,
the solver's returned preload is the global one). Switching between them moves the actuators by
centimetres, so the controller
  - keeps the branch it is on (the minimum nearest its present preload with the same sign) until the
    global minimum is better by a configured advantage (hysteresis):
        Phi_branch - Phi_global > max(switch_rel_advantage * |Phi_branch|, switch_abs_advantage)
    (Phi in the objective's units; the weighted fit with its default weights 1/t² is the sum of the
    squared relative stiffness errors), so noise on a near tie (e.g. the twins +-s* at the neutral
    pose, where Phi is even in s) cannot toggle it; a branch whose minimum has vanished is left at once;
  - moves its commanded preload toward the chosen minimum at most preload_rate [N/s]: every
    intermediate step is the 'preload' solution at the ramped s, an equilibrium of the same pose and
    load within the limits (the admissible preloads form an interval, limits.preload_interval; the
    solve verifies limits and stability, a failing step is reported and not commanded).
Single-minimum objectives pass through unchanged (their branch is chosen by the warm start).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

MULTI_MINIMUM_OBJECTIVES = ("weighted_fit", "min_energy")   # the global objectives of solve_inverse


@dataclass(frozen=True)
class BranchConfig:
    preload_rate: float = 800.0          # [N/s] commanded preload change during a transition
    switch_rel_advantage: float = 0.3    # [-] of the present branch's objective value
    switch_abs_advantage: float = 1e-4   # [objective units] floor of the advantage

    def __post_init__(self):
        for name in ("preload_rate", "switch_rel_advantage", "switch_abs_advantage"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"branch {name}: must be a finite number >= 0, got {v!r}")
        if not self.preload_rate > 0.0:
            raise ValueError(f"branch preload_rate: must be > 0 N/s, got {self.preload_rate!r}")


@dataclass(frozen=True)
class BranchState:
    """What ControllerState reports: branch = sign of the preload of the minimum being followed
    (+1 / -1, 0 before the first solve or at s = 0); transition True while the commanded preload
    ramps toward it; progress in [0, 1] of the present transition (1 when none); preload_command
    and preload_goal [N]; switches = transitions started since the controller started."""
    branch: int = 0
    transition: bool = False
    progress: float = 1.0
    preload_command: float = math.nan
    preload_goal: float = math.nan
    switches: int = 0


def _sign(s: float) -> int:
    return 1 if s > 0.0 else (-1 if s < 0.0 else 0)


class BranchTracker:
    """Follows one preload branch, switching with hysteresis and a rate-limited ramp (module doc)."""

    def __init__(self, config: BranchConfig):
        self.config = config
        # the first solve's global minimum is taken as it is; after that the branch is kept across
        # faults and re-enables (the drives hold the actuators, hence the branch, meanwhile)
        self._s_cmd: float | None = None     # preload commanded [N]
        self._goal: float | None = None      # preload of the minimum followed [N]
        self._start: float | None = None     # preload where the present transition started [N]
        self.state = BranchState()

    def _followed(self, minima):
        """The minimum (s, value) of the branch being followed: the one nearest the last goal with
        the same sign, None when that branch has no minimum now."""
        goal = self._goal
        same = [m for m in minima if _sign(m[0]) == _sign(goal) or m[0] == goal]
        if not same:
            return None
        return min(same, key=lambda m: abs(m[0] - goal))

    def choose_goal(self, minima, global_s: float) -> tuple[float, bool]:
        """(preload of the minimum to follow [N], whether that starts a switch of branch)."""
        if self._goal is None:
            return global_s, False
        best = min(minima, key=lambda m: abs(m[0] - global_s))  # the global entry
        mine = self._followed(minima)
        if mine is None:
            return global_s, True
        if mine[0] == best[0]:
            return mine[0], False
        cfg = self.config
        advantage = mine[1] - best[1]
        if advantage > max(cfg.switch_rel_advantage * abs(mine[1]), cfg.switch_abs_advantage):
            return global_s, True
        return mine[0], False

    def follow(self, solution, dt: float, solve_preload):
        """The solution to command this step for the global solve `solution` (success True):
        `solution` itself when the followed minimum is the global one and the ramp has arrived,
        else solve_preload(s) (an InverseResult with objective 'preload' at the same pose and
        load) at the followed minimum or the ramped preload. Updates self.state."""
        if solution.objective not in MULTI_MINIMUM_OBJECTIVES or len(solution.preload_minima) == 0:
            self._goal = self._s_cmd = solution.preload
            self.state = BranchState(_sign(solution.preload), False, 1.0, solution.preload, solution.preload,
                                     self.state.switches)
            return solution
        goal, switching = self.choose_goal(solution.preload_minima, solution.preload)
        switches = self.state.switches
        if switching:
            switches += 1
            self._start = self._s_cmd
        s_lo, s_hi = solution.preload_range
        s_cmd = goal if self._s_cmd is None else min(max(self._s_cmd, s_lo), s_hi)
        step = self.config.preload_rate * max(dt, 0.0)
        if abs(goal - s_cmd) <= step:
            s_cmd = goal
        else:
            s_cmd += math.copysign(step, goal - s_cmd)
        self._goal, self._s_cmd = goal, s_cmd
        transition = s_cmd != goal
        if transition and self._start is None:
            self._start = s_cmd
        progress = 1.0
        if transition:
            span = abs(goal - self._start)
            progress = 1.0 - abs(goal - s_cmd) / span if span > 0.0 else 1.0
        else:
            self._start = None
        self.state = BranchState(_sign(goal), transition, max(0.0, min(1.0, progress)), s_cmd, goal, switches)
        if s_cmd == solution.preload:
            return solution
        out = solve_preload(s_cmd)
        # the global solve's reachable ranges hold for the same pose and load
        return replace(out, _reachable=dict(solution._reachable), _range_source=solution._range_source)
