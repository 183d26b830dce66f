"""The mode names the report knows: their order in tables and plots, the zero-shot ones, the blending ones.

They come from the mode registry (:mod:`blend_rl.shaping.modes`); every other module of :mod:`blend_rl.report`
takes the mode lists from here; a new mode also gets a colour in
:data:`blend_rl.report.plots._COLORS`.

A run's modes are read under their :func:`~blend_rl.shaping.modes.variant_label` (``q_init+ec``, ``value[0,1]``,
``value_corrected~fade``: the run's shaping options that change what a mode computes), so that runs differing in
those options stay apart; :func:`is_zero_shot` and :func:`is_blend` judge a label by its registry mode.
"""

from __future__ import annotations

from blend_rl.shaping.modes import REGISTRY as MODE_REGISTRY
from blend_rl.shaping.modes import base_mode, variant_label

MODE_ORDER = tuple(MODE_REGISTRY)  # the registry's order: none, potentials, rewards, warm starts, zero-shot
ZERO_SHOT = tuple(m for m, e in MODE_REGISTRY.items() if e.kind == "zero_shot")
BLEND_MODES = tuple(m for m, e in MODE_REGISTRY.items() if e.kind in ("potential", "reward"))


def is_zero_shot(label: str) -> bool:
    """A zero-shot mode, or a variant of one (``q_sum+ec``)."""
    return base_mode(label) in ZERO_SHOT


def is_blend(label: str) -> bool:
    """A blending mode (potential or reward), or a variant of one (``value[0,1]``)."""
    return base_mode(label) in BLEND_MODES


__all__ = ["BLEND_MODES", "MODE_ORDER", "ZERO_SHOT", "base_mode", "is_blend", "is_zero_shot", "variant_label"]
