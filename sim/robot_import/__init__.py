"""Bring your own robot: ``aer robot import`` and ``aer robot check`` (thesis 1.6.2, 7.2, 7.5).

- :mod:`~aer_robot.sim.robot_import.source`: a model file (MJCF, URDF) into an ``MjSpec``, assets
  resolved or replaced, the files it loads (the robot hash);
- :mod:`~aer_robot.sim.robot_import.roles`: the roles (the project's DOF names) and their
substitutes;
- :mod:`~aer_robot.sim.robot_import.analyse`: which model joint plays which role, its sign and zero;
- :mod:`~aer_robot.sim.robot_import.servofile`: pypot JSON, TOML or CSV servo tables;
- :mod:`~aer_robot.sim.robot_import.importer`: writing the robot TOML;
- :mod:`~aer_robot.sim.robot_import.edit`: the load-time edits
(:func:`aer_robot.sim.models.load_robot_model`);
- :mod:`~aer_robot.sim.robot_import.check`: checking a config against its model, the picture sheet;
- :mod:`~aer_robot.sim.robot_import.cli`: the commands.
"""
