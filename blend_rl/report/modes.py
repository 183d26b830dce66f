"""The mode names the report knows: their order in tables and plots, the zero-shot ones, the blending ones.

Every other module of :mod:`blend_rl.report` takes the mode lists from here; a new mode also gets a colour in
:data:`blend_rl.report.plots._COLORS`.
"""

from __future__ import annotations

MODE_ORDER = ("none", "value", "value_corrected", "log_policy", "advantage", "q_init", "q_sum", "gpi")
ZERO_SHOT = ("q_sum", "gpi")
BLEND_MODES = ("value", "value_corrected", "log_policy", "advantage")
