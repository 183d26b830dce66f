"""The drum run schema (``schema/env/drumkit``, :class:`DrumEnvConfig`) takes each env option's default from the
env's own options (DrumKitConfig) unless it writes a run default of its own, which then differs from the env's; its
types are the env's (or narrow the env's ``Any``), and a run that sets nothing builds the run schema's defaults."""

from __future__ import annotations

import dataclasses
from typing import Any, get_args, get_origin, get_type_hints

from omegaconf import OmegaConf

from blend_rl.drum.config import ENV_DEFAULT_ONLY, NEURAL_ENV_KEYS, RUN_OPTIONS, DrumEnvConfig, drumkit_options
from blend_rl.drum.policy import shipped_policy_dir
from blend_rl.envs.drumkit.config import DrumKitConfig


def _defaults(cls) -> dict:
    out = {}
    for f in dataclasses.fields(cls):
        out[f.name] = f.default_factory() if f.default is dataclasses.MISSING else f.default
    return out


def _as_yaml(value):
    return list(value) if isinstance(value, tuple) else value


def test_each_run_option_takes_the_env_default_or_one_that_differs():
    env, run = _defaults(DrumKitConfig), _defaults(DrumEnvConfig)
    own = {f.name for f in dataclasses.fields(DrumEnvConfig) if not f.metadata.get("env_default")}
    taken = {k: (run[k], env[k]) for k in RUN_OPTIONS if k not in own and run[k] != _as_yaml(env[k])}
    assert taken == {}, f"run options marked as the env's default that differ from DrumKitConfig's: {taken}"
    restated = sorted(k for k in RUN_OPTIONS if k in own and run[k] == _as_yaml(env[k]))
    assert restated == [], f"DrumEnvConfig writes DrumKitConfig's own default for {restated}: use _env(name)"
    assert {k for k in RUN_OPTIONS if k in own} == {"skills", "render_width", "render_height", "shadow_size", "camera"}
    assert set(RUN_OPTIONS) | set(ENV_DEFAULT_ONLY) == set(env)
    assert set(run) == {"name", "kind", "pads", *RUN_OPTIONS, *NEURAL_ENV_KEYS}


def _yaml_type(annotation: Any) -> Any:
    if get_origin(annotation) is tuple:
        args = [a for a in get_args(annotation) if a is not Ellipsis]
        return list[args[0]]
    return annotation


def test_each_run_option_has_the_env_type_or_narrows_its_any():
    env, run = get_type_hints(DrumKitConfig), get_type_hints(DrumEnvConfig)
    differ = {k: (run[k], env[k]) for k in RUN_OPTIONS if env[k] is not Any and run[k] != _yaml_type(env[k])}
    assert differ == {}, f"DrumEnvConfig types that differ from DrumKitConfig's: {differ}"


def test_a_run_that_sets_nothing_builds_the_run_schema_defaults():
    options = drumkit_options({"kind": "drumkit"})
    env, run = _defaults(DrumKitConfig), _defaults(DrumEnvConfig)
    expected = {k: (tuple(run[k]) if isinstance(env[k], tuple) else run[k]) for k in RUN_OPTIONS}
    assert {k: options[k] for k in RUN_OPTIONS} == expected
    assert options["kit"] is None and options["skills"] == "data/drum/skills.pt"
    DrumKitConfig(**options)  # every key is an env option


def test_saved_configs_of_the_shipped_policy_have_exactly_the_schema_keys():
    saved = OmegaConf.load(shipped_policy_dir() / ".hydra" / "config.yaml").env
    assert set(saved) == {f.name for f in dataclasses.fields(DrumEnvConfig)}
    merged = OmegaConf.merge(OmegaConf.structured(DrumEnvConfig), saved)  # the schema still types every value
    assert merged.max_delta == 0.2 and merged.camera == "side"
