"""The engine's model as a plain NumPy loop: an independent test oracle and a speed baseline.

This is the servo step of ``jaxnav.rollout`` written the way a straightforward port of the
paper's MATLAB would look: float64 NumPy arrays within a step, Python loops over the robot
substeps, the servo steps and the trials. It imports no JAX (not even through other
``jaxnav`` modules); the engine's ``Params`` / ``Static`` / ``State`` are read with
``np.asarray`` only. (Importing it as ``jaxnav.numpy_loop`` runs the package's
``__init__``, which does import JAX; the module itself needs none of it.)

Each servo step (10 Hz) does what the engine's step does for the dynamics:

    sense (field value and centerline distance under each robot, print banding seen through
    the sensor's footprint, grey map, quantization and saturation, sensor noise; tracking
    delay and noise on the poses; with ``uplink``, the readings and poses late or lost on
    their way to the workstation)
    -> s (eqs. 6-7) -> AN command (eqs. 3-5) -> resolved rate (eq. 2, Appendix A)
    -> world to body frame -> speed limits -> servo link (dropout, latency, jitter)
    -> robots (wheel PID, motor with its own gain, encoders, kinematics with each wheel's own
    radius, slip on the body velocity), ``substeps`` times.

and keeps the few termination flags that decide whether a trial still moves (goal reached
and held, a robot off the mat, a non-finite state, the trial's duration); the engine's other
metric accumulators are not replicated.

Where it computes the same quantity as the engine, it does so by another route, so that it
checks the engine rather than repeating it:

- centerline distance: the exact real roots of the quintic stationarity condition
  ``(u(v) - X) u'(v) + (v - Y) = 0`` (eigenvalues of its companion matrix) instead of the
  engine's sampled grid plus clipped Newton steps;
- robot velocities: the 15 x 15 analytic Jacobian ``J(R) = dC/dR`` of the forward kinematics
  (eqs. 8-22) and ``np.linalg.solve(J, C_dot)`` (eq. 2 as the paper writes it), instead of the
  engine's forward-mode derivative of the closed-form inverse kinematics;
- wheel kinematics: the 3 x 3 wheel matrix inverted numerically once, instead of the engine's
  closed form; the midpoint heading of each substep by ``cos``/``sin`` of the angle itself,
  instead of the engine's recurrence of small rotations; angle wrapping by ``np.mod``.

Random numbers come from a ``numpy.random.Generator``; they do not reproduce the engine's
streams, but with the ``noise=none`` preset every effect is multiplied by zero and a step
agrees with the engine's to float32 rounding.

API: ``params_from``, ``state_from``, ``step``, ``run``, ``run_trials``.
The package: ``params`` (parameters and state), ``layers`` (field and cluster space) and
``step`` (the servo step and the loops). Its modules import one another relatively, so that
the package loads on its own, without ``jaxnav`` (see tests/test_numpy_loop.py).
"""

from .layers import forward, jacobian, project, read, resolved_rate, value_and_distance
from .params import N_ROBOTS, NEVER, NPParams, NPState, params_from, state_from, wrap
from .step import run, run_trials, step, tracked

__all__ = [
    "NEVER",
    "N_ROBOTS",
    "NPParams",
    "NPState",
    "forward",
    "jacobian",
    "params_from",
    "project",
    "read",
    "resolved_rate",
    "run",
    "run_trials",
    "state_from",
    "step",
    "tracked",
    "value_and_distance",
    "wrap",
]
