"""Robot plants: one module per kind, each registered in :mod:`mjswarm.robot.kinds` (family
``"plant"``): :mod:`~mjswarm.robot.plants.point_mass` (the paper's eq. 1, the default) and
:mod:`~mjswarm.robot.plants.diff_drive` (two driven wheels on MuJoCo contacts)."""

from mjswarm.robot.plants import point_mass, diff_drive  # noqa: F401, I001 - the default first
from mjswarm.robot.plants.diff_drive import DiffDrive
from mjswarm.robot.plant import Plant

__all__ = ["DiffDrive", "Plant"]
