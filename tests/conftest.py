"""Every process of a test run shares one compilation cache and sees one CPU device.

The suite's time is mostly XLA compiling sweep programs. Each test process (each
pytest-xdist worker) turns JAX's persistent compilation cache on before it compiles
anything, in the directory the command's own runs use (``JAXNAV_CACHE_DIR``, default
``~/.cache/jaxnav/xla``; empty on a fresh CI machine), so a program one test compiled is
loaded by any other test, worker or subprocess sweep that runs it. The sweeps the tests start
as subprocesses inherit one CPU device, as the workers have: then a program is the same
program in every process, and one loaded from the cache needs no second compilation for a
second device (``jaxnav.engine.runner.Runner.compile``). Tests of several devices set their
own count (tests/test_sweep.py).
"""

from jaxnav.engine import runner

# Before JAX starts its backend (the test modules import it after this file).
runner.use_all_cpu_cores(count=1)


def pytest_configure(config):
    runner.use_compilation_cache()
