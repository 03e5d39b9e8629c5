"""A learned controller: ``python -m jaxnav.learn [overrides] [learn.KEY=VALUE ...]``
(docs/learned-controller.md).

Trains a small neural adaptive-navigation law (``jaxnav.learn.policy``: an MLP from the
cluster's differential readings to the cluster command, bounded by the paper's setpoints) by
evolution strategies on the exact simulator with the testbed's effects (``noise=calibrated``
by default), on a mix of the paper's experiments, then validates it against the paper's law
on held-out trials (another seed) with the tuner's paired criterion, each experiment one
comparison of a Holm-adjusted family: it is better when it is better in some experiment and
worse in none. For example::

    python -m jaxnav.learn learn.generations=150

**Search** (``jaxnav.learn.train``): a warm start by imitation of the saturated
proportional laws, then separable CMA-ES (the ``cmaes`` package the calibration uses), each
generation's candidates x scenarios x trials one batch of one compiled program, on fresh
trials each generation (common random numbers across candidates); the search's state is
checkpointed every generation, and a run started again in its directory resumes.

**Written** (``hydra.run.dir=DIR``, default ``outputs/learn/DATE/TIME``):
``conf/controller/learned.yaml`` and its weights ``conf/controller/learned.npz``
(``python -m jaxnav.sweep --config-dir DIR/conf controller=learned`` runs the policy),
``history.csv`` (one row per generation: the objective's mean and best, sigma, simulated
cluster-steps; written as the generations go),
``checkpoint.pkl``, ``validation/`` (the held-out sweep), ``validation.csv`` and
``validation.md`` (per scenario and law: success with its Wilson interval, tracking RMS, time
to goal, and the learned policy's paired verdict), ``figures/learn_history.{pdf,png}`` and
``learn.log``.
"""

from jaxnav.learn.job import LearnConfig, compose_learn, learn, main
from jaxnav.learn.policy import features, forward, mlp

__all__ = ["LearnConfig", "compose_learn", "features", "forward", "learn", "main", "mlp"]
