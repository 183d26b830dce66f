"""Stroke skills, re-exported: they live in :mod:`blend_rl.envs.drumkit.skills` (the drum kit env's ``promp``
reward term needs them, and the env package imports nothing from ``blend_rl.drum``)."""

from blend_rl.envs.drumkit.skills import StrokeSkills, stroke_phase, stroke_phases_by_pad

__all__ = ["StrokeSkills", "stroke_phase", "stroke_phases_by_pad"]
