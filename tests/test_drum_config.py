"""The drum run schema (``schema/env/drumkit``) is generated from the env's own options: one declaration and one
default per option, and a run that sets nothing builds the env's defaults."""

from __future__ import annotations

import dataclasses

from omegaconf import OmegaConf

from blend_rl.drum.config import ENV_DEFAULT_ONLY, NEURAL_ENV_KEYS, RUN_OPTIONS, DrumEnvConfig, drumkit_options
from blend_rl.drum.policy import shipped_policy_dir
from blend_rl.envs.drumkit.config import DrumKitConfig


def _defaults(cls) -> dict:
    out = {}
    for f in dataclasses.fields(cls):
        out[f.name] = f.default_factory() if f.default is dataclasses.MISSING else f.default
    return out


def test_every_run_option_takes_the_env_default():
    env, run = _defaults(DrumKitConfig), _defaults(DrumEnvConfig)
    differ = {
        k: (run[k], env[k]) for k in RUN_OPTIONS if run[k] != (list(env[k]) if isinstance(env[k], tuple) else env[k])
    }
    assert not differ, f"run schema defaults differ from DrumKitConfig's: {differ}"
    assert set(RUN_OPTIONS) | set(ENV_DEFAULT_ONLY) == set(env)
    assert set(run) == {"name", "kind", "pads", *RUN_OPTIONS, *NEURAL_ENV_KEYS}


def test_a_run_that_sets_nothing_builds_the_env_defaults():
    options = drumkit_options({"kind": "drumkit"})
    expected = {k: v for k, v in _defaults(DrumKitConfig).items() if k in RUN_OPTIONS}
    assert {k: options[k] for k in RUN_OPTIONS} == expected
    assert options["kit"] is None
    DrumKitConfig(**options)  # every key is an env option


def test_saved_configs_of_the_shipped_policy_have_exactly_the_schema_keys():
    saved = OmegaConf.load(shipped_policy_dir() / ".hydra" / "config.yaml").env
    assert set(saved) == {f.name for f in dataclasses.fields(DrumEnvConfig)}
    merged = OmegaConf.merge(OmegaConf.structured(DrumEnvConfig), saved)  # the schema still types every value
    assert merged.max_delta == 0.2 and merged.camera == "side"
