"""Per-pad stroke skills: the ProMP "subskills" of the thesis's drumming experiment (Chapter 6, Eq. 6.1).

A :class:`StrokeSkills` holds, for every drum pad, a list of ProMPs (e.g. soft / medium / loud strokes) over
the arm's joint positions (optionally positions + velocities, ``[q, qdot]`` layout of :mod:`blend_rl.promp`).
Each ProMP describes one stroke over a fixed *stroke window* around a note's onset::

    window = [onset - pre_s, onset + post_s],   phase = (t - (onset - pre_s)) / (pre_s + post_s)

so phase 0 is the start of the upswing, phase ``pre_s / (pre_s + post_s)`` (0.7 by default) is the
onset (the moment the stick should hit the pad), and phase 1 is the end of the follow-through.
:meth:`StrokeSkills.log_density` is the inner term of Eq. 6.1, ``log sum_i exp(log p_j(i))`` for pad ``j``.

Overlapping windows. Notes on the same pad can be closer than ``pre_s + post_s`` (e.g. 250 ms apart with
the default 0.5 s window), so a time ``t`` can lie in several windows of one pad. :func:`stroke_phase`
resolves this with one rule, used everywhere (env reward, trajectory optimisation):

    **At time t, the active window of a pad is that of the nearest upcoming-or-current note on that pad:**
    the earliest note whose window has not yet ended (``onset + post_s >= t``); it is active iff its
    window has already started (``t >= onset - pre_s``).

So a stroke keeps the arm until its follow-through ends, then the next note's window takes over part-way
through its upswing (its phase then starts above 0). Windows are closed intervals at both ends.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from blend_rl.promp import ProMP
from blend_rl.versioned import FileFormat

__all__ = ["StrokeSkills", "stroke_phase", "stroke_phases_by_pad"]

FORMAT = FileFormat(
    "blend_rl.drum.StrokeSkills",
    1,
    what="stroke skills",
    fix="make them with `python -m blend_rl.drum.fit_skills --demos data/drum/demos.npz --out data/drum/skills.pt`",
)


def stroke_phase(t: Any, onsets: Any, pre_s: float = 0.35, post_s: float = 0.15) -> tuple[Any, Any, Any]:
    """Phase of the active stroke window at times ``t`` for the notes of ONE pad (vectorised).

    Args:
        t: times (any shape, or a scalar), seconds, in the same clock as ``onsets``.
        onsets: onset times (N,) of the notes of one pad; any order (indices refer to the given order).
        pre_s, post_s: window extent before / after each onset.

    Returns:
        ``(phase, active, note_index)``, each of ``t``'s shape: ``phase`` in [0, 1] where active (0
        elsewhere), ``active`` a bool mask, ``note_index`` the index into ``onsets`` of the active note
        (-1 where inactive). See the module docstring for the overlap rule (nearest upcoming-or-current
        note). Torch in -> torch out (``phase`` is differentiable w.r.t. a float tensor ``t``); else numpy.
    """
    if pre_s < 0 or post_s < 0 or pre_s + post_s <= 0:
        raise ValueError(f"need pre_s, post_s >= 0 with pre_s + post_s > 0, got {pre_s!r}, {post_s!r}")
    length = float(pre_s + post_s)
    if isinstance(t, Tensor) or isinstance(onsets, Tensor):
        tt = torch.as_tensor(t)
        if not tt.is_floating_point():
            tt = tt.to(torch.float64)
        on = torch.as_tensor(onsets, dtype=tt.dtype, device=tt.device).reshape(-1)
        n = on.shape[0]
        if n == 0:
            zeros = torch.zeros_like(tt)
            return (
                zeros,
                torch.zeros(tt.shape, dtype=torch.bool, device=tt.device),
                torch.full(tt.shape, -1, dtype=torch.long, device=tt.device),
            )
        order = torch.argsort(on)
        sorted_on = on[order]
        pos = torch.searchsorted(sorted_on, (tt - post_s).detach().contiguous(), right=False)
        valid = pos < n
        posc = pos.clamp(max=n - 1)
        onset = sorted_on[posc]
        active = valid & (tt >= onset - pre_s)
        phase = torch.where(active, (tt - (onset - pre_s)) / length, torch.zeros_like(tt))
        index = torch.where(active, order[posc], torch.full_like(posc, -1))
        return phase, active, index
    tt = np.asarray(t, dtype=np.float64)
    on = np.asarray(onsets, dtype=np.float64).reshape(-1)
    n = on.shape[0]
    if n == 0:
        return np.zeros(tt.shape), np.zeros(tt.shape, dtype=bool), np.full(tt.shape, -1, dtype=np.int64)
    order = np.argsort(on, kind="stable")
    sorted_on = on[order]
    pos = np.searchsorted(sorted_on, tt - post_s, side="left")
    valid = pos < n
    posc = np.minimum(pos, n - 1)
    onset = sorted_on[posc]
    active = valid & (tt >= onset - pre_s)
    phase = np.where(active, (tt - (onset - pre_s)) / length, 0.0)
    index = np.where(active, order[posc], -1).astype(np.int64)
    return phase, active, index


def stroke_phases_by_pad(
    t: Any,
    onsets: Any,
    note_pads: Sequence[str],
    pads: Sequence[str],
    pre_s: float = 0.35,
    post_s: float = 0.15,
) -> dict[str, tuple[Any, Any, Any]]:
    """:func:`stroke_phase` for every pad of a multi-pad score.

    ``onsets`` (N,) and ``note_pads`` (N,) describe the whole score; returns ``pad -> (phase, active,
    note_index)`` for every name in ``pads``, with ``note_index`` indexing the whole score (-1 inactive).
    """
    note_pads = list(note_pads)
    is_torch = isinstance(t, Tensor) or isinstance(onsets, Tensor)
    on_all = torch.as_tensor(onsets).reshape(-1) if is_torch else np.asarray(onsets, np.float64).reshape(-1)
    if len(note_pads) != on_all.shape[0]:
        raise ValueError(f"onsets has {on_all.shape[0]} entries but note_pads has {len(note_pads)}")
    out: dict[str, tuple[Any, Any, Any]] = {}
    for pad in pads:
        sel = np.array([i for i, p in enumerate(note_pads) if p == pad], dtype=np.int64)
        phase, active, idx = stroke_phase(t, on_all[torch.as_tensor(sel)] if is_torch else on_all[sel], pre_s, post_s)
        if is_torch:
            sel_t = torch.as_tensor(sel, device=idx.device)
            glob = sel_t[idx.clamp(min=0)] if sel.size else idx
            idx = torch.where(active, glob, torch.full_like(idx, -1))
        else:
            glob = sel[np.maximum(idx, 0)] if sel.size else idx
            idx = np.where(active, glob, -1)
        out[pad] = (phase, active, idx)
    return out


@dataclass
class StrokeSkills:
    """Per-pad stroke ProMPs (the thesis's 'subskills'): pad name -> list of ProMPs (e.g. soft/medium/loud).

    Every ProMP is over the arm's joint positions (``n_dof`` = arm dof), all with the same ``n_dof``.
    ``with_velocities`` selects whether states are scored as positions (D = dof) or positions + velocities
    (D = 2 dof, ``[q, qdot]``). The stroke window and phase are defined in the module docstring.
    """

    promps: dict[str, list[ProMP]]  # pad name -> stroke styles; each a ProMP over the arm's joints
    pre_s: float = 0.35  # a stroke window starts this long before the onset ...
    post_s: float = 0.15  # ... and ends this long after it
    with_velocities: bool = False  # score [q] or [q, qdot] (positions first, see blend_rl.promp)

    def __post_init__(self) -> None:
        if not isinstance(self.promps, Mapping) or len(self.promps) == 0:
            raise ValueError("StrokeSkills needs at least one pad: promps must map pad name -> list of ProMPs")
        promps: dict[str, list[ProMP]] = {}
        dof = None
        for pad, lst in self.promps.items():
            if not isinstance(pad, str) or not pad:
                raise ValueError(f"pad names must be non-empty strings, got {pad!r}")
            if isinstance(lst, ProMP):
                lst = [lst]
            lst = list(lst)
            if not lst:
                raise ValueError(f"pad {pad!r} has an empty ProMP list; give at least one ProMP per pad")
            for i, p in enumerate(lst):
                if not isinstance(p, ProMP):
                    raise ValueError(f"promps[{pad!r}][{i}] is a {type(p).__name__}, expected a ProMP")
                if dof is None:
                    dof = p.n_dof
                elif p.n_dof != dof:
                    raise ValueError(
                        f"promps[{pad!r}][{i}] has n_dof={p.n_dof} but other ProMPs have n_dof={dof}; "
                        "all stroke ProMPs must be over the same arm joints"
                    )
            promps[pad] = lst
        self.promps = promps
        self.pre_s = float(self.pre_s)
        self.post_s = float(self.post_s)
        if self.pre_s < 0 or self.post_s < 0 or self.pre_s + self.post_s <= 0:
            raise ValueError(f"need pre_s, post_s >= 0 and pre_s + post_s > 0, got {self.pre_s}, {self.post_s}")
        self.with_velocities = bool(self.with_velocities)

    # ---- properties ----------------------------------------------------------------------------------------

    @property
    def pads(self) -> tuple[str, ...]:
        """Pad names, in insertion order."""
        return tuple(self.promps)

    @property
    def dof(self) -> int:
        """Arm dof of every ProMP."""
        return next(iter(self.promps.values()))[0].n_dof

    @property
    def state_dim(self) -> int:
        """Dimension D of the states :meth:`log_density` expects: dof, or 2 dof with velocities."""
        return self.dof * (2 if self.with_velocities else 1)

    @property
    def window_s(self) -> float:
        """Length of one stroke window, ``pre_s + post_s``."""
        return self.pre_s + self.post_s

    @property
    def onset_phase(self) -> float:
        """Phase of the onset inside the window, ``pre_s / (pre_s + post_s)``."""
        return self.pre_s / self.window_s

    def phase(self, t: Any, onsets: Any) -> tuple[Any, Any, Any]:
        """:func:`stroke_phase` with this object's window."""
        return stroke_phase(t, onsets, self.pre_s, self.post_s)

    # ---- density -------------------------------------------------------------------------------------------

    def log_density(self, pad: str, state: Any, phase: Any) -> Tensor:
        """``log sum_i exp(log p_i(state | phase))`` over pad's ProMPs (Eq. 6.1 inner term).

        ``state`` (..., D) with D = :attr:`state_dim`, ``phase`` (...,) broadcastable against
        ``state.shape[:-1]``; returns (...,) in the ProMPs' dtype. Pure torch and differentiable w.r.t.
        ``state`` and ``phase`` (tensor inputs keep their graph; numpy / floats are converted).
        """
        if pad not in self.promps:
            raise KeyError(f"no stroke ProMPs for pad {pad!r}; known pads: {', '.join(self.pads)}")
        first = self.promps[pad][0]
        y = state.to(first.dtype) if isinstance(state, Tensor) else torch.as_tensor(state, dtype=first.dtype)
        if y.ndim == 0 or y.shape[-1] != self.state_dim:
            what = "positions+velocities" if self.with_velocities else "positions"
            raise ValueError(
                f"state must have last dimension {self.state_dim} ({what} of a {self.dof}-dof arm), "
                f"got shape {tuple(y.shape)}"
            )
        z = phase.to(first.dtype) if isinstance(phase, Tensor) else torch.as_tensor(phase, dtype=first.dtype)
        logs = [p.log_prob(y, z, with_velocities=self.with_velocities) for p in self.promps[pad]]
        if len(logs) == 1:
            return logs[0]
        return torch.logsumexp(torch.stack(torch.broadcast_tensors(*logs), dim=0), dim=0)

    # ---- persistence ---------------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Plain dict (tensors, lists, scalars); loadable with ``torch.load(..., weights_only=True)``."""
        return {
            **FORMAT.header(),
            "pre_s": self.pre_s,
            "post_s": self.post_s,
            "with_velocities": self.with_velocities,
            "pads": list(self.pads),
            "promps": {pad: [p.state_dict() for p in lst] for pad, lst in self.promps.items()},
        }

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any]) -> StrokeSkills:
        """Inverse of :meth:`state_dict` (checks the format tag)."""
        FORMAT.check(state, "StrokeSkills.from_state_dict")  # another format or version: one ValueError line
        saved = state["promps"]
        pads = state.get("pads", list(saved))
        promps = {pad: [ProMP.from_state_dict(s) for s in saved[pad]] for pad in pads}
        return cls(promps, float(state["pre_s"]), float(state["post_s"]), bool(state["with_velocities"]))

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`state_dict` to one ``.pt`` file."""
        FORMAT.save(self.state_dict(), path)

    @classmethod
    def load(cls, path: str | os.PathLike[str], map_location: torch.device | str | None = None) -> StrokeSkills:
        """Read a file written by :meth:`save` with ``weights_only=True``."""
        return cls.from_state_dict(FORMAT.load(path, map_location=map_location))

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> StrokeSkills:
        """Copy with every ProMP moved (see :meth:`ProMP.to`)."""
        return StrokeSkills(
            {pad: [p.to(device, dtype) for p in lst] for pad, lst in self.promps.items()},
            self.pre_s,
            self.post_s,
            self.with_velocities,
        )
