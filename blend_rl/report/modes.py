"""The mode names the report knows: their order in tables and plots, the zero-shot ones, the blending ones.

They come from the mode registry (:mod:`blend_rl.shaping.modes`); every other module of :mod:`blend_rl.report`
takes the mode lists from here; a new mode also gets a colour in
:data:`blend_rl.report.plots._COLORS`.
"""

from __future__ import annotations

from blend_rl.shaping.modes import REGISTRY as MODE_REGISTRY

MODE_ORDER = tuple(MODE_REGISTRY)  # the registry's order: none, potentials, rewards, warm starts, zero-shot
ZERO_SHOT = tuple(m for m, e in MODE_REGISTRY.items() if e.kind == "zero_shot")
BLEND_MODES = tuple(m for m, e in MODE_REGISTRY.items() if e.kind in ("potential", "reward"))
