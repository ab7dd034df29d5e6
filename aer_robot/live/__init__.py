"""Live puppeteering (issue 8; thesis 10.2.6, 7.3.3, 6.3): trigger actions and play
tension, intensity and tempo in real time.

- :mod:`aer_robot.live.splice`: exact cuts, splits, settles and velocity-matched starts on
  transition elements (7.2, 6.1.2).
- :mod:`aer_robot.live.timeline`: the take timeline, the real MPI (7.4) run per action and
  spliced, shared by the live session and by re-planning its recording.
- :mod:`aer_robot.live.planner`: the incremental planner (commit horizon, one or two actions
  ahead, controls, idle weight shifts, hold/rest/stop) and the recording.
- :mod:`aer_robot.live.session`: the control loop, clocks, the Output protocol and
  :func:`~aer_robot.live.session.run_live`.
- :mod:`aer_robot.live.inputs`: OSC over UDP, MIDI, keyboard (range checks, rate limits,
  tokens); :mod:`aer_robot.live.mapping` reads the mapping file; :mod:`aer_robot.live.events`.

This package never imports ``sim`` or ``hardware``: outputs are passed in (``sim.live_output``
implements the Output protocol for MuJoCo).
"""
