"""mjswarm: swarm robots in MuJoCo, reproducing Yazici & Temeltas, "Performance Comparison for
Aggregation and Formation of Swarm Robots".

Importing mjswarm defaults ``MUJOCO_GL`` to ``egl`` (off-screen rendering without a display);
it must be set before MuJoCo is first imported, so set it yourself to use another backend.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
