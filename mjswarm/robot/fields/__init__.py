"""Potential-field reference velocities for aggregation and formation (paper Section III).

Each robot ``i`` follows ``v_ref_i = f_att(p_i, p_t) + sum_o f_rep(p_i, p_o) + sum_j
f_int(p_i, p_j)``: an attraction to the target, a repulsion from every sensed obstacle and an
interaction with every sensed neighbour. Row ``i`` depends only on robot ``i``'s own state and
on what it senses (the target always; obstacles and neighbours within ``sensing_range``).

One module per field kind, each registered in :mod:`mjswarm.robot.kinds`:
:mod:`~mjswarm.robot.fields.elkilany2020` (second key study),
:mod:`~mjswarm.robot.fields.merheb2018` (first key study) and
:mod:`~mjswarm.robot.fields.olfati2006` (the alpha-lattice of Olfati-Saber 2006, for N robots);
what they share is in :mod:`~mjswarm.robot.fields.common`.
"""

from mjswarm.robot.fields.common import clip_speed
from mjswarm.robot.fields.elkilany2020 import Elkilany2020, elkilany2020
from mjswarm.robot.fields.merheb2018 import Merheb2018, merheb2018, merheb2018_printed
from mjswarm.robot.fields.olfati2006 import Olfati2006, olfati2006

__all__ = [
    "Elkilany2020",
    "Merheb2018",
    "Olfati2006",
    "clip_speed",
    "elkilany2020",
    "merheb2018",
    "merheb2018_printed",
    "olfati2006",
]
