"""Configuration: Hydra structured configs behind ``conf/``, and their conversion to Params.

``conf/`` holds the values (the paper's, or ours with a note where the paper gives none); the
schema's dataclasses give every key its type and range (``schema``). ``compose`` reads
``conf/`` with Hydra's compose API and command-line style overrides (``compose``), checks it
(``validate``) and explains a bad override in one line; ``build`` turns a composed config
into the ``jaxnav.model.rollout.Params`` pytree and the
``jaxnav.model.rollout.Static`` shape settings (``build``, with the fields of
``conf/field/`` in ``fields``); ``keys`` documents the schema's keys (units, labels).
"""

from jaxnav.engine.config.build import TESTBED_EFFECTS, build, paper_params
from jaxnav.engine.config.compose import (
    GROUPS,
    OVERRIDE_FORMS,
    PRIMARY,
    RUN_GROUPS,
    compose,
    compose_with_choices,
    default_choice,
    explain,
    file_keys,
    group_choices,
    group_file,
    input_errors,
    search_dirs,
    search_path,
    typed,
)
from jaxnav.engine.config.fields import read_image, resolve_image
from jaxnav.engine.config.keys import (
    UNIT_SUFFIXES,
    exact,
    known_keys,
    schema_comments,
    schema_owner,
    unit_of,
    value_label,
)
from jaxnav.engine.config.schema import (
    AT_LEAST_1,
    CONF_DIR,
    IN_SOURCE_TREE,
    NON_NEGATIVE,
    POSITIVE,
    PROBABILITY,
    SWEEPS_DIR,
    Allowed,
    Config,
    ConfigError,
    ControllerConfig,
    FieldConfig,
    NoiseConfig,
    RobotConfig,
    ScenarioConfig,
    SimConfig,
    flat,
    param,
    plain,
)
from jaxnav.engine.config.validate import (
    check_allowed,
    effective,
    legs,
    schema_fields,
    substeps,
    validate,
)

__all__ = [
    "AT_LEAST_1",
    "CONF_DIR",
    "GROUPS",
    "IN_SOURCE_TREE",
    "NON_NEGATIVE",
    "OVERRIDE_FORMS",
    "PRIMARY",
    "RUN_GROUPS",
    "POSITIVE",
    "PROBABILITY",
    "SWEEPS_DIR",
    "TESTBED_EFFECTS",
    "UNIT_SUFFIXES",
    "Allowed",
    "Config",
    "ConfigError",
    "ControllerConfig",
    "FieldConfig",
    "NoiseConfig",
    "RobotConfig",
    "ScenarioConfig",
    "SimConfig",
    "build",
    "check_allowed",
    "compose",
    "compose_with_choices",
    "default_choice",
    "effective",
    "exact",
    "file_keys",
    "explain",
    "group_choices",
    "group_file",
    "input_errors",
    "known_keys",
    "legs",
    "paper_params",
    "param",
    "flat",
    "plain",
    "read_image",
    "resolve_image",
    "schema_comments",
    "schema_fields",
    "schema_owner",
    "search_dirs",
    "search_path",
    "substeps",
    "typed",
    "unit_of",
    "validate",
    "value_label",
]
