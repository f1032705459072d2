"""The robots' on-board loop: potential fields, speed controllers and the plant, pure NumPy (no
MuJoCo, no files). Importing it registers the built-in kinds (:mod:`mjswarm.robot.kinds`)."""

from mjswarm.robot import controllers, fields, plants  # noqa: F401 - each kind module registers itself
