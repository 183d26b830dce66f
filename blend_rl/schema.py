"""The whole config schema the entry points compose: :func:`register_configs`.

The schemas live with the code they configure: the generic root and the tabular groups in :mod:`blend_rl.config`,
the neural groups in :mod:`blend_rl.neural.config`, the drum groups (and the top-level ``score`` key, and
``evaluate.py``'s root) in :mod:`blend_rl.drum.config`. Each later one extends the root registered before it, so
this module fixes their order; it sits above all three (the generic ``blend_rl.config`` imports neither of the
others). Everything here is light: ``train.py --help`` imports it.
"""

from __future__ import annotations

from hydra.core.config_store import ConfigStore

from blend_rl.config import register_base_configs
from blend_rl.drum.config import register_drum_configs
from blend_rl.neural.config import register_neural_configs

__all__ = ["register_configs"]


def register_configs() -> None:
    """Register every schema; called by the entry points before Hydra composes the config."""
    cs = ConfigStore.instance()
    register_base_configs(cs)
    register_neural_configs(cs)  # neural groups (collector, checkpoint) and top-level keys (resume)
    register_drum_configs(cs)  # drum groups, the top-level `score` key, and evaluate.py's schema (last: extends both)
