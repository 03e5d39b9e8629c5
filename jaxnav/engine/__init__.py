"""The engine: the model run at scale, below the commands.

``config`` turns Hydra configurations into the model's parameters; ``batch`` runs one
compiled program over a batch of trials; ``design`` and ``stats`` are a sweep's points and
its summaries; ``population`` optimises a batch-evaluated loss (CMA-ES); ``launch`` runs
shards through Hydra's launchers.

A module here imports from :mod:`jaxnav.model` and this package, never from the commands
above it (checked by the import contract in ``pyproject.toml``).
"""
