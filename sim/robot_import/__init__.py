"""Bring your own robot: ``aer robot import`` and ``aer robot check`` (thesis 1.6.2, 7.2, 7.5).

Modules: ``source`` (a model file, MJCF or URDF, into an ``MjSpec``; the files it loads),
``roles`` (the project's DOF names and their substitutes), ``analyse`` (which model joint
plays which role, its sign and zero), ``servofile`` (servo tables), ``importer`` (writing
the robot TOML), ``edit`` (the load-time edits of :func:`aer_robot.sim.models.load_robot_model`),
``check`` (a config against its model, the picture sheet) and ``cli`` (the commands).
docs/robots.md, "Imported robots".
"""
