"""The summary of one run (``mjswarm run``, ``--json``): a typed :class:`RunSummary` and its text.

Verdicts that mean what they say for any N (``docs/phases.md``):

* up to three robots, the paper's: the final formation is *achieved* when every robot–robot
  distance is within 10 % of ``d_des`` and every robot–target distance within 10 % of the
  deploy distance (:class:`PaperFormation`; 4.69 m / 2.72 m against 5 m / 2.88 m passes);
* above three, Olfati-Saber's: the final formation is a connected *quasi-lattice*
  (:class:`LatticeFormation`: energy / d² ≤ 0.01, ≥ 90 % of the proximity edges within ±10 %
  of d), and deployment is the share of robots inside the deploy region
  (:func:`~mjswarm.analysis.rule.deploy_radius`) with the centroid's distance to the target
  (:class:`Deployment`); the run is *deployed* when at least 90 % are inside.

Times in seconds, distances in metres, forces in newtons; ``None`` for what never happened.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from mjswarm.analysis.pairs import COMPLETE_MAX_ROBOTS
from mjswarm.analysis.rule import DEPLOYED_FRACTION, EVENT_KINDS

FORMATION_TOLERANCE = 0.10  # relative error under which a final formation counts as achieved


@dataclass(frozen=True)
class PaperFormation:
    """The paper's verdict on the final formation of up to three robots (the 10 % rule)."""

    desired_robot_robot: float  # [m]
    desired_robot_target: float  # [m]
    max_relative_error_robot_robot: float
    max_relative_error_robot_target: float
    achieved: bool

    def line(self) -> str:
        want = f"{self.desired_robot_robot:g} m / {self.desired_robot_target:g} m"
        if self.achieved:
            return f"  formation achieved: within 10 % of the desired {want}"
        return f"  formation misses the desired {want} (robot-robot / robot-target)"


@dataclass(frozen=True)
class LatticeFormation:
    """Olfati-Saber's verdict on the final formation of N > 3 robots: a quasi-lattice."""

    rule: str  # always "quasi-lattice"
    desired_distance: float  # [m]
    energy: float | None  # final deviation energy / d²
    energy_max: float
    within: float | None  # final share of proximity edges within the band
    within_min: float
    edges: int
    components: int
    achieved: bool

    def line(self) -> str:
        what = "a quasi-lattice" if self.achieved else "not a quasi-lattice"
        comps = f"{self.components} component{'s' if self.components != 1 else ''}"
        return (
            f"  formation is {what} of side {self.desired_distance:g} m: energy/d² "
            f"{_num(self.energy, 4)} (<= {self.energy_max:g}), {_pct(self.within)} of "
            f"{self.edges} edges within ±10 % (>= {_pct(self.within_min)}), {comps}"
        )


@dataclass(frozen=True)
class Deployment:
    """Deployment of N > 3 robots at the last sample."""

    region_radius: float  # [m] deploy region around the target (rule.deploy_radius)
    inside: int  # robots within region_radius of the target
    fraction_inside: float
    fraction_needed: float
    centroid_distance: float  # [m] from the robots' centroid to the target
    deployed: bool

    def line(self) -> str:
        verdict = "deployed" if self.deployed else "not deployed"
        return (
            f"  deployment: {self.inside} robots ({_pct(self.fraction_inside)}) within "
            f"{self.region_radius:.1f} m of the target, centroid {self.centroid_distance:.2f} m "
            f"from it: {verdict} (needs {_pct(self.fraction_needed)})"
        )


@dataclass(frozen=True)
class RunSummary:
    """What one run measured (see the module docstring); :meth:`to_dict` is its JSON."""

    scenario: str
    field: str
    controller: str
    n_robots: int
    n_obstacles: int
    duration: float  # [s]
    timestep: float  # [s]
    phases: dict[str, float | None]  # EVENT_KINDS -> time [s] or None
    final_robot_target: list[float]  # [m] (N,)
    final_robot_robot: list[float] | None  # [m] every pair, None above 100 robots
    min_robot_robot: float | None  # [m]
    min_robot_obstacle: float | None  # [m]
    formation: PaperFormation | LatticeFormation
    deployment: Deployment | None  # N > 3 only
    collisions: int
    max_force: float  # [N]
    max_speed: float  # [m/s]
    wall_time: float  # [s]
    lattice: dict | None  # mjswarm.analysis.formation.run_report (+ separations)
    robustness: dict | None = None  # mjswarm.analysis.robustness.of_run

    @property
    def paper_rules(self) -> bool:
        """The paper's 3-robot verdicts apply (``n_robots <= 3``)."""
        return self.n_robots <= COMPLETE_MAX_ROBOTS

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``mjswarm run --json`` (the paper's keys for up to three robots)."""
        d = {
            "scenario": self.scenario,
            "field": self.field,
            "controller": self.controller,
            "n_robots": self.n_robots,
            "n_obstacles": self.n_obstacles,
            "duration": self.duration,
            "timestep": self.timestep,
            "phases": dict(self.phases),
            "final_robot_target": self.final_robot_target,
            "final_robot_robot": self.final_robot_robot,
            "min_robot_robot": self.min_robot_robot,
            "min_robot_obstacle": self.min_robot_obstacle,
            "formation": asdict(self.formation),
        }
        if self.deployment is not None:
            d["deployment"] = asdict(self.deployment)
        d.update(
            collisions=self.collisions,
            max_force=self.max_force,
            max_speed=self.max_speed,
            wall_time=self.wall_time,
            lattice=self.lattice,
            robustness=self.robustness,
        )
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunSummary:
        """The summary of :meth:`to_dict`'s JSON (a ``summary.json`` or a sweep row)."""
        f = d["formation"]
        formation = LatticeFormation(**f) if f.get("rule") == "quasi-lattice" else None
        formation = formation or PaperFormation(**f)
        dep = d.get("deployment")
        return cls(
            **{k: d.get(k) for k in _PLAIN},
            phases={k: d["phases"].get(k) for k in EVENT_KINDS},
            formation=formation,
            deployment=None if dep is None else Deployment(**dep),
            wall_time=d.get("wall_time", math.nan),
            lattice=d.get("lattice"),
            robustness=d.get("robustness"),
        )

    def format(self) -> str:
        """A Table-III-style text summary."""
        ph = self.phases
        lines = [
            f"scenario {self.scenario}: field {self.field}, controller {self.controller}, "
            f"{self.n_robots} robots, {self.duration:g} s at dt = {self.timestep:g} s",
            f"  aggregation (gathering) time       {_sec(ph['gathering_end'])}",
            f"  obstacle avoidance start           {_sec(ph['obstacle_start'])}",
            f"  obstacle avoidance end             {_sec(ph['obstacle_end'])}",
            f"  deployment start                   {_sec(ph['deployment_start'])}",
        ]
        if self.paper_rules:
            lines += [
                f"  deployment end                     {_sec(ph['deployment_end'])}",
                f"  final robot-target distance        {_span(self.final_robot_target)} m",
                f"  final robot-robot distance         {_span(self.final_robot_robot)} m",
            ]
        else:
            nn = (self.lattice or {}).get("final_nearest_neighbour")
            near = "-" if not nn else f"{nn['min']:.3f}..{nn['max']:.3f} (mean {nn['mean']:.3f})"
            lines += [
                f"  deployed from                      {_sec(ph['deployment_end'])}",
                f"  final robot-target distance        {_span(self.final_robot_target)} m",
                f"  final nearest-neighbour distance   {near} m",
            ]
        lines.append(
            f"  min robot-robot / robot-obstacle   {_num(self.min_robot_robot)} / "
            f"{_num(self.min_robot_obstacle)} m"
        )
        if self.deployment is not None:
            lines.append(self.deployment.line())
        lines += [
            self.formation.line(),
            _lattice_line(self.lattice),
            f"  collisions {self.collisions}, max |u| {self.max_force:.2f} N, "
            f"max speed {self.max_speed:.2f} m/s, wall {self.wall_time:.1f} s",
        ]
        rob = self.robustness or {}
        if "failed" in rob:  # faults (issue 25): what failed, and what is left of the formation
            failed = ", ".join(f"{m} {k}" for m, k in rob["failed"].items() if k) or "none"
            w = rob["working"]
            lines.append(f"  failed robots: {failed}; working {w['robots']} in "
                         f"{w['components']} component(s), nearest to the target "
                         f"{_num(w['target_min'])} m")  # fmt: skip
        return "\n".join(lines)


_PLAIN = (
    "scenario", "field", "controller", "n_robots", "n_obstacles", "duration", "timestep",
    "final_robot_target", "final_robot_robot", "min_robot_robot", "min_robot_obstacle",
    "collisions", "max_force", "max_speed",
)  # fmt: skip


def paper_formation(robot_robot, robot_target, d_des: float, d_target: float) -> PaperFormation:
    """Whether the final formation is the desired one: every robot-robot distance within
    ``FORMATION_TOLERANCE`` (10 %) of ``d_des`` and every robot-target distance within 10 % of
    the deployment distance. The paper calls 4.69 m / 2.72 m against 5 m / 2.88 m a success
    (6 % off) and 2.49 m / 1.44 m a failure (50 % off); 10 % separates the two."""
    err_rr = max((abs(x - d_des) / d_des for x in robot_robot), default=0.0)
    err_rt = max((abs(x - d_target) / d_target for x in robot_target), default=0.0)
    return PaperFormation(
        desired_robot_robot=d_des,
        desired_robot_target=d_target,
        max_relative_error_robot_robot=err_rr,
        max_relative_error_robot_target=err_rt,
        achieved=bool(err_rr <= FORMATION_TOLERANCE and err_rt <= FORMATION_TOLERANCE),
    )


def lattice_formation(lattice: dict) -> LatticeFormation:
    """The quasi-lattice verdict of a run's ``lattice`` report (its final snapshot)."""
    f = lattice["final"]
    energy, within = f["energy"], f["within"]
    achieved = (
        f["components"] == 1
        and energy is not None
        and within is not None
        and energy <= lattice["energy_max"]
        and within >= lattice["within_min"]
    )
    return LatticeFormation(
        rule="quasi-lattice",
        desired_distance=lattice["desired_distance"],
        energy=energy,
        energy_max=lattice["energy_max"],
        within=within,
        within_min=lattice["within_min"],
        edges=f["edges"],
        components=f["components"],
        achieved=bool(achieved),
    )


def deployment(final_rt, centroid_distance: float, radius: float, deployed: bool) -> Deployment:
    """The :class:`Deployment` of final robot–target distances ``final_rt`` [m]; ``deployed``
    is whether the phases found the deployed stretch (``deployment_end``)."""
    inside = sum(1 for x in final_rt if x <= radius)
    return Deployment(
        region_radius=radius,
        inside=inside,
        fraction_inside=inside / max(len(final_rt), 1),
        fraction_needed=DEPLOYED_FRACTION,
        centroid_distance=centroid_distance,
        deployed=deployed,
    )


def format_summary(summary: RunSummary | dict[str, Any]) -> str:
    """:meth:`RunSummary.format` of a summary or of its JSON."""
    if isinstance(summary, dict):
        summary = RunSummary.from_dict(summary)
    return summary.format()


def _lattice_line(lat: dict | None) -> str:
    if lat is None:
        return "  lattice: -"
    f = lat["final"]
    t_q = lat["time_to_quasi_lattice"]
    return (
        f"  lattice (r = {lat['kappa']:g} d): energy/d² {_num(f['energy'], 4)}, "
        f"{_pct(f['within'])} of {f['edges']} edges within ±{lat['tolerance']:.0%}, "
        f"{f['components']} component{'s' if f['components'] != 1 else ''}, "
        f"quasi-lattice {'never' if t_q is None else f'from {t_q:.2f} s'}"
    )


def _sec(x) -> str:
    return "never" if x is None else f"{x:.2f} s"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def _num(x, digits: int = 3) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isinf(x)) else f"{x:.{digits}f}"


def _span(values: list[float] | None) -> str:
    if not values:
        return "-"
    lo, hi = min(values), max(values)
    return f"{lo:.3f}" if hi - lo < 5e-4 else f"{lo:.3f}..{hi:.3f}"
