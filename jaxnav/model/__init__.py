"""The model: the paper's layers and the time step, pure JAX with no I/O.

The layers follow the paper's Fig. 1, field to robots:
``field`` -> ``sensing`` -> ``supervisor`` (state machine) -> ``navigation`` -> ``cluster``
-> ``network`` (the servo link) -> ``omnidrive`` (robots). ``controller`` is the interface a
control law implements (the observation in, the cluster command out; the shipped laws are
its implementations), ``rollout`` the step and the time loop, ``metrics`` its online
accumulators, ``scenario`` the start poses and goals. Below them: ``angles`` (wrapping, fast
trigonometry), ``lanes`` (the batch-last array layout), ``randoms`` (the step's random
numbers) and ``smooth`` (the switch to the differentiable simulator).

A module here imports only from this package, JAX and NumPy (checked by the import
contract in ``pyproject.toml``).
"""
