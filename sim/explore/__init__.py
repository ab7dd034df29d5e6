"""``aer explore``: grids of variants of a performance, rehearsed in parallel (thesis 1.2,
9.3: aesthetic exploration is trying variants and refining the one that reads best).

:mod:`~aer_robot.sim.explore.variants` (the product of sketches, edits files and varied lines),
:mod:`~aer_robot.sim.explore.worker` (one variant: plan, rehearse, validate, report),
:mod:`~aer_robot.sim.explore.runner` (a local process pool, or Ray actors on a cluster),
:mod:`~aer_robot.sim.explore.results` (``results.csv`` as rows finish),
:mod:`~aer_robot.sim.explore.gallery`
(contact grid, ``index.html``), :mod:`aer_robot.sim.commands.explore` (the ``aer`` command).
docs/explore.md. The package imports nothing itself (``aer`` starts as fast with it).
"""
