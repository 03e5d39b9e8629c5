"""The engine: the model run at scale, below the commands.

``config`` turns Hydra configurations into the model's parameters; ``batch`` runs one
compiled program over a batch of trials; ``design`` and ``stats`` are a sweep's points and
its summaries, ``columns`` each primitive's error columns, ``indices`` a design's sensitivity
indices; ``population`` optimises a batch-evaluated loss (CMA-ES).

A sweep: ``plan`` parses its overrides into a grid, ``runner`` runs it on the local devices
(``run_sweep``, the programmatic entry point), ``rundir`` is its run directory (chunks,
resume, merging; what ``analysis`` reads), ``records`` the table of its recorded trials;
``launch`` runs its shards through Hydra's launchers and ``shards`` keeps track of which
run where.

A module here imports from ``jaxnav.model`` and this package, never from the commands
above it (checked by the import contract in ``pyproject.toml``).
"""
