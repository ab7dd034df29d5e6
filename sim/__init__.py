"""The simulation layer: rehearsing a movement plan on MuJoCo before a real robot runs it.

The thesis rehearses its motion either kinematically (joint angles played back, 7.5) or
through a dynamic simulation driven by the antagonistic controller (7.7). Here both run on
MuJoCo models of our servo robots: ``sim.models`` loads a robot's MJCF (``sim/models/*.xml``)
together with its robot config TOML, which is the one source of truth for joint names,
order and limits. ``aer_robot`` (the planning core) never imports this package.
"""
