"""Plain names, units and directions of the sweep's metric columns (the report's vocabulary).

:data:`METRIC_INFO` maps a column of :data:`mjswarm.sweep.execute.METRICS` to a
:class:`Metric`: what a reader calls it, its unit, the factor from the stored SI value to the
shown one (``step_cost`` is stored in seconds and shown in microseconds) and which way is better
(``"lower"``, ``"higher"`` or ``None`` where neither is).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Metric:
    name: str  # the column
    label: str  # plain name
    unit: str  # of the shown value ("" for a pure number)
    scale: float = 1.0  # shown = stored * scale
    better: str | None = "lower"  # "lower", "higher" or None

    def title(self) -> str:
        """``label [unit]``."""
        return f"{self.label} [{self.unit}]" if self.unit else self.label


_INFO = (
    Metric("gathering_end", "gathering time", "s"),
    Metric("obstacle_start", "obstacle avoidance start", "s", better=None),
    Metric("obstacle_end", "obstacle avoidance end", "s"),
    Metric("deployment_start", "deployment start (first robot at the target)", "s"),
    Metric("deployment_end", "deployed from (distances settled)", "s"),
    Metric("obstacle_duration", "time spent avoiding obstacles", "s"),
    Metric("deployment_duration", "deployment duration", "s"),
    Metric("rt_error_desired", "worst final robot-target error vs the deploy distance", "m"),
    Metric("rr_error_desired", "worst final robot-robot error vs the desired distance", "m"),
    Metric("rt_error_eq", "worst final robot-target error vs the field's equilibrium", "m"),
    Metric("rr_error_eq", "worst final robot-robot error vs the field's equilibrium", "m"),
    Metric("min_robot_robot", "closest approach of two robots", "m", better="higher"),
    Metric("min_robot_obstacle", "closest approach to an obstacle", "m", better="higher"),
    Metric("max_force", "largest control force |u|", "N"),
    Metric("max_speed", "top speed", "m/s", better=None),
    Metric("wall_time", "simulation wall time", "s"),
    Metric("step_cost", "wall time per physics step", "µs", scale=1e6),
    Metric("lattice_energy", "final lattice deviation energy / d²", ""),
    Metric("lattice_within", "final edges within ±10 % of d", "%", scale=100.0, better="higher"),
    Metric("lattice_time", "time to a quasi-lattice", "s"),
    Metric("nn_mean", "mean final nearest-neighbour distance", "m", better=None),
    Metric("nn_max", "largest final nearest-neighbour distance", "m"),
    Metric("lattice_components", "final components of the proximity graph", ""),
    Metric("robot_contacts", "robot-robot contacts in the run", ""),
    Metric("settled_at", "settled at the target from (max speed < 0.05 m/s for 5 s)", "s"),
    Metric("collisions", "contact onsets", ""),
    Metric("achieved", "final formation achieved", "", better="higher"),
    Metric("safety", "safety (1 - collisions / pairs)", "", better="higher"),
    Metric("order_final", "final neighbours' velocity order", "", better=None),
    Metric("union_final", "final union of the proximity graph", "", better="higher"),
    Metric("vicsek_final", "final Vicsek order", "", better=None),
    Metric("n_failed", "robots failed", ""),
    Metric("working_components", "final components of the working robots", ""),
    Metric("working_target_min", "nearest working robot to the target", "m"),
)
METRIC_INFO: dict[str, Metric] = {m.name: m for m in _INFO}


def info(name: str) -> Metric:
    """The :class:`Metric` of a column (a bare one, named after itself, for other columns)."""
    return METRIC_INFO.get(name) or Metric(name, name.replace("_", " "), "", better=None)
