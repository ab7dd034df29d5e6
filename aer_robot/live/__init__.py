"""Live puppeteering (issue 8; thesis 10.2.6, 7.3.3, 6.3): trigger actions and play
tension, intensity and tempo in real time. The incremental planner is
:mod:`aer_robot.live.planner` (with :mod:`~aer_robot.live.controls`,
:mod:`~aer_robot.live.intensity`, :mod:`~aer_robot.live.solve_ahead`,
:mod:`~aer_robot.live.takes`), the take timeline :mod:`~aer_robot.live.timeline`, the splices
:mod:`~aer_robot.live.splice`, the control loop :mod:`~aer_robot.live.session`, the inputs
:mod:`~aer_robot.live.inputs`. Never imports ``sim`` or ``hardware``; module map: docs/live.md.
"""
