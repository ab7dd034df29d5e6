"""``aer explore``: grids of variants of a performance, rehearsed in parallel (thesis 1.2,
9.3: aesthetic exploration is trying variants and refining the one that reads best).

:mod:`~sim.explore.variants` (the product of sketches, edits files and varied lines),
:mod:`~sim.explore.worker` (one variant: plan, rehearse, validate, report),
:mod:`~sim.explore.runner` (a local process pool, or Ray actors on a cluster),
:mod:`~sim.explore.results` (``results.csv`` as rows finish), :mod:`~sim.explore.gallery`
(contact grid, ``index.html``), :mod:`sim.commands.explore` (the ``aer`` command).
docs/explore.md. The package imports nothing itself (``aer`` starts as fast with it).
"""
