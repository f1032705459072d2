"""mjswarm: swarm robots in MuJoCo, reproducing Yazici & Temeltas, "Performance Comparison for
Aggregation and Formation of Swarm Robots"."""

__version__ = "0.1.0"
