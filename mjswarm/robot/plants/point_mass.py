"""The point-mass plant of eq. (1) (:class:`mjswarm.robot.plant.Plant`) as the registered plant
kind ``point_mass``, the default: a 1 kg body on two slide joints driven by two force motors."""

from __future__ import annotations

from mjswarm.robot.kinds import Kind, register
from mjswarm.robot.plant import Plant


def pack(params: Plant, context=None) -> tuple[float, ...]:
    """The point-mass words of the compiled law (``Plant.pack``)."""
    return params.pack()


KIND = register(
    Kind(
        family="plant",
        name="point_mass",
        params=Plant,
        summary="point mass on two slide joints, m dv/dt = u - c|v|v (eq. 1)",
        doc="docs/plants/point_mass.md",
        pack=pack,
        kernels={},
    )
)
