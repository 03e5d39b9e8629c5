"""Shards through Hydra's launcher plugins: one sweep as N jobs on processes or cluster nodes.

``python -m jaxnav.sweep ... shards=N hydra/launcher=joblib`` (or ``submitit_local``,
``submitit_slurm``, any installed launcher; Hydra's ``basic`` runs them one after another in
this process) prepares the sweep's directory, then launches one job per unfinished shard:
``resume=DIR shard=I shards=N``. Each job rebuilds the sweep from ``DIR/sweep.yaml``, checks
that its code makes the same rows (the identity), runs its contiguous slice of rows on all of
its local devices and writes them to ``DIR/chunks/``; shard 0 also records the trajectories.
Each job's task is ``jaxnav.engine.runner.shard_job``, handed in by the runner. When the
launcher returns, ``jaxnav.engine.rundir.finish`` merges the chunks, or names the shards
that failed. The shards share nothing but the directory, so it must be on a file system that
every node sees.

We drive the launcher ourselves, as Hydra's own sweeper does, instead of going through
``@hydra.main --multirun``: the sweeper raises at the first failed job, while a sweep must
keep the shards that finished and name the ones that did not.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import platform
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from omegaconf import DictConfig

from jaxnav.engine import config
from jaxnav.engine.config import ConfigError
from jaxnav.engine.rundir import IncompleteSweep
from jaxnav.engine.shards import LAUNCHER_ENV, running_elsewhere

if TYPE_CHECKING:
    from hydra._internal.hydra import Hydra

TASK = "jaxnav_shard"  # Hydra's job name
log = logging.getLogger("jaxnav.sweep")


def _hydra_error(err: Exception) -> ConfigError:
    """A Hydra error about the launcher overrides as one line."""
    from hydra.core.config_store import ConfigStore
    from hydra.errors import MissingConfigException

    if isinstance(err, MissingConfigException) and "hydra/launcher" in str(err):
        known = sorted(
            n.removesuffix(".yaml") for n in ConfigStore.instance().list("hydra/launcher")
        )
        return ConfigError(
            f"hydra/launcher: no such launcher ({str(err).splitlines()[0]}); installed: "
            f"{', '.join(known)} (the joblib and submitit launchers come with "
            f"pip install -e '.[cluster]')"
        )
    return ConfigError(" ".join(str(err).splitlines()[:2]))  # Hydra's own words


@dataclasses.dataclass
class Launch:
    """A Hydra launcher, configured for one sweep directory, and the task its jobs run.

    Attributes:
        hydra: Hydra's own ``hydra._internal.hydra.Hydra``, which holds the config loader.
        cfg: Hydra's composed config, with the launcher's settings (``configure``).
        task: one shard's job: its config -> the shard index
            (``jaxnav.engine.runner.shard_job``).
    """

    hydra: Hydra
    cfg: DictConfig
    task: Callable[[DictConfig], int]  # one shard's job: its config -> the shard index

    def run(self, out: Path, shards_todo: list[int], shards: int) -> dict[int, str]:
        """Launch one job per shard in ``shards_todo`` and wait for them (which rows are
        there, ``jaxnav.engine.rundir.finish`` reads from the directory). If the launcher
        itself stops (a job killed under submitit, a refused submission), it first waits for
        the shards still running on this host.

        Args:
            out: the sweep's run directory.
            shards_todo: the shards to run (an empty list launches nothing).
            shards: the sweep's number of shards.

        Returns:
            Shard -> error for the jobs that failed (every shard of ``shards_todo``, if the
                launcher itself stopped and none may still run elsewhere).

        Raises:
            IncompleteSweep: if the launcher itself stopped and some shards may still run
                on other hosts.
        """
        from hydra._internal.callbacks import Callbacks
        from hydra.core.global_hydra import GlobalHydra
        from hydra.core.plugins import Plugins
        from hydra.core.utils import JobStatus
        from hydra.types import HydraContext

        if not shards_todo:
            return {}
        name = self.cfg.hydra.runtime.choices["hydra/launcher"]
        log.info(
            "sweep: launching shard(s) %s of %d through hydra/launcher=%s",
            ", ".join(map(str, shards_todo)),
            shards,
            name,
        )
        GlobalHydra.instance().clear()
        GlobalHydra.instance().initialize(self.hydra)
        root = logging.getLogger()
        handlers, level = root.handlers[:], root.level  # launchers set up Hydra's logging
        # Jobs on this host stop when the launcher is gone (jaxnav.engine.shards).
        os.environ[LAUNCHER_ENV] = f"{platform.node()} {os.getpid()}"
        flags = os.environ.get("XLA_FLAGS")
        if flags is not None:  # each job sets its own device count (its node's cores)
            os.environ["XLA_FLAGS"] = re.sub(
                r"--xla_force_host_platform_device_count=\S+", "", flags
            ).strip()
        try:
            launcher = Plugins.instance().instantiate_launcher(
                hydra_context=HydraContext(
                    config_loader=self.hydra.config_loader, callbacks=Callbacks(self.cfg)
                ),
                task_function=self.task,
                config=self.cfg,
            )
            jobs = [
                [f"resume='{Path(out).resolve()}'", f"shard={i}", f"shards={shards}"]
                for i in shards_todo
            ]
            returns = launcher.launch(jobs, initial_job_idx=0)
        except Exception as err:  # a job that died (submitit), a refused submission
            log.exception("sweep: hydra/launcher=%s stopped", name)
            # The launcher stops at the first dead job; the others may still be running.
            elsewhere = running_elsewhere(Path(out), shards_todo)
            if elsewhere:
                raise IncompleteSweep(
                    f"{out}: hydra/launcher={name} stopped: {err!r}; shard(s) "
                    f"{', '.join(map(str, elsewhere))} may still be running on other hosts "
                    f"(their logs: {Path(out) / 'shards'}); when none is, `python -m "
                    f"jaxnav.sweep resume={out}` runs the ones that lack rows"
                ) from err
            said = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
            return {i: f"hydra/launcher={name} stopped ({said})" for i in shards_todo}
        finally:
            GlobalHydra.instance().clear()
            for h in root.handlers:
                if h not in handlers:
                    h.close()
            root.handlers[:], root.level = handlers, level
            if flags is not None:
                os.environ["XLA_FLAGS"] = flags
        failures = {
            i: repr(ret._return_value)
            for i, ret in zip(shards_todo, returns, strict=True)
            if ret.status != JobStatus.COMPLETED
        }
        for i, why in failures.items():
            log.error("sweep: shard %d of %d failed: %s", i, shards, why)
        return failures


def configure(overrides: list[str], out: Path, task: Callable[[DictConfig], int]) -> Launch:
    """Compose Hydra's own config with the command line's ``hydra/...`` and ``hydra.*``
    overrides, each shard's job running ``task`` and writing to ``DIR/shards/I/``.

    Args:
        overrides: the command line's ``hydra/...`` and ``hydra.*`` overrides
            (``Plan.hydra``).
        out: the sweep's run directory, ``DIR``.
        task: one shard's job: its config -> the shard index
            (``jaxnav.engine.runner.shard_job``).

    Returns:
        The configured launcher.

    Raises:
        ConfigError: for a launcher that is not installed (naming those that are), or a bad
            launcher setting (Hydra's own words).
    """
    from hydra._internal.hydra import Hydra
    from hydra.core.global_hydra import GlobalHydra
    from hydra.types import RunMode

    GlobalHydra.instance().clear()
    hydra = Hydra.create_main_hydra2(TASK, config.search_path())
    try:
        cfg = hydra.compose_config(
            config.PRIMARY,
            [
                *overrides,
                f"hydra.sweep.dir='{Path(out).resolve() / 'shards'}'",
                "hydra.sweep.subdir=${shard}",
                "hydra.job.chdir=false",
                # Jobs log to the console, and each shard to shards/I/shard.log; the
                # console is stderr: a sweep's stdout is its summary.
                "hydra/job_logging=stdout",
                "hydra.hydra_logging.handlers.console.stream=ext://sys.stderr",
                "hydra.job_logging.handlers.console.stream=ext://sys.stderr",
            ],
            run_mode=RunMode.MULTIRUN,
            with_log_configuration=False,
        )
    except Exception as err:
        raise _hydra_error(err) from err
    finally:
        GlobalHydra.instance().clear()
    return Launch(hydra, cfg, task)
