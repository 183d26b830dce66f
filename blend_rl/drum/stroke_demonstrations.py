"""Stroke demonstrations: the data the stroke ProMPs are fitted on, its file format and its loader.

:class:`Demonstrations` holds ``field[pad][style]`` arrays (simulated joint positions and velocities, impact speeds,
contact-time errors) recorded by the scripted teacher (:mod:`blend_rl.drum.teacher`, which documents how each
stroke is played and recorded) and read by :mod:`blend_rl.drum.fit_skills`.

Files
-----
:meth:`Demonstrations.save` writes one compressed ``.npz`` (arrays ``<pad>/<style>/<field>``, ``times`` and
a ``meta`` JSON string) plus a human-readable JSON sidecar (same name, ``.json``) with the settings and
summary statistics; :func:`load_demonstrations` reads and validates it. Regenerate the shipped data with::

    python -m blend_rl.drum.teacher --out data/drum/demos.npz
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from blend_rl.run_folder import atomic_write_text
from blend_rl.versioned import FileFormat

__all__ = [
    "FIELDS_1D",
    "FIELDS_3D",
    "REGENERATE_HINT",
    "DemoDataError",
    "Demonstrations",
    "load_demonstrations",
]

FIELDS_3D = ("positions", "velocities")
FIELDS_1D = ("impact_speeds", "contact_errors", "timing_jitter")
REGENERATE_HINT = "regenerate with `python -m blend_rl.drum.teacher --out data/drum/demos.npz`"


class DemoDataError(ValueError):
    """Demonstration data that cannot be used (bad shapes, NaN, too few demos, missing pads/styles)."""


FORMAT = FileFormat(
    "blend_rl.drum.Demonstrations",
    1,
    what="stroke demonstrations",
    fix=REGENERATE_HINT,
    error=DemoDataError,
)


def _nested(value: Any, name: str) -> dict[str, dict[str, np.ndarray]]:
    out: dict[str, dict[str, np.ndarray]] = {}
    for pad, per in value.items():
        if not isinstance(per, Mapping):
            raise DemoDataError(f"Demonstrations: '{name}' of pad {pad!r} must map style -> array, got {type(per)}")
        out[pad] = {}
        for style, a in per.items():
            try:
                out[pad][style] = np.asarray(a, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise DemoDataError(
                    f"Demonstrations: array '{pad}/{style}/{name}' is not numeric ({exc}); {REGENERATE_HINT}"
                ) from exc
    return out


@dataclass
class Demonstrations:
    """Stroke demonstrations: ``field[pad][style]`` arrays for every pad and style.

    Attributes:
        positions: ``pad -> style -> (N, T, dof)`` simulated joint positions [rad].
        velocities: ``pad -> style -> (N, T, dof)`` simulated joint velocities [rad/s].
        impact_speeds: ``pad -> style -> (N,)`` tip speed at the first contact [m/s].
        contact_errors: ``pad -> style -> (N,)`` simulated contact time minus the score onset [s].
        timing_jitter: ``pad -> style -> (N,)`` the deliberate part of that error (the teacher aimed at it).
        times: ``(T,)`` sample times relative to the onset (= the simulated contact) [s].
        pre_s, post_s: the window ``[onset - pre_s, onset + post_s]``; ``times`` spans it.
        dof: arm degrees of freedom (4 or 7).
        settings: generation settings (kit, styles, teacher config, seed, ...) for the record.
    """

    positions: dict[str, dict[str, np.ndarray]]
    velocities: dict[str, dict[str, np.ndarray]]
    impact_speeds: dict[str, dict[str, np.ndarray]]
    contact_errors: dict[str, dict[str, np.ndarray]]
    timing_jitter: dict[str, dict[str, np.ndarray]]
    times: np.ndarray
    pre_s: float = 0.35
    post_s: float = 0.15
    dof: int = 7
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=np.float64)
        self.pre_s = float(self.pre_s)
        self.post_s = float(self.post_s)
        self.dof = int(self.dof)
        for name in FIELDS_3D + FIELDS_1D:
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise DemoDataError(f"Demonstrations.{name} must map pad -> style -> array, got {type(value)}")
            setattr(self, name, _nested(value, name))
        self.validate()

    # ---- structure -----------------------------------------------------------------------------------------

    @property
    def pads(self) -> tuple[str, ...]:
        """Pad names (order of generation = kit order)."""
        return tuple(self.positions)

    @property
    def styles(self) -> tuple[str, ...]:
        """Style names of the first pad (every pad has the same styles; see :meth:`validate`)."""
        return tuple(next(iter(self.positions.values())))

    @property
    def n_steps(self) -> int:
        """Samples per demonstration, ``len(times)``."""
        return int(self.times.shape[0])

    def n_demos(self, pad: str, style: str) -> int:
        """Number of demonstrations of ``style`` on ``pad``."""
        return int(self.positions[pad][style].shape[0])

    def phases(self) -> np.ndarray:
        """Stroke phase of every sample, ``(times + pre_s) / (pre_s + post_s)`` in [0, 1]."""
        return (self.times + self.pre_s) / (self.pre_s + self.post_s)

    def select(self, pads: Sequence[str] | None = None, styles: Sequence[str] | None = None) -> Demonstrations:
        """A copy restricted to ``pads`` / ``styles`` (in the given order); clear error if one is missing."""
        pads = list(self.pads if pads is None else pads)
        styles = list(self.styles if styles is None else styles)
        self.require(pads, styles)
        out = {
            name: {p: {s: getattr(self, name)[p][s] for s in styles} for p in pads} for name in FIELDS_3D + FIELDS_1D
        }
        return Demonstrations(**out, times=self.times, pre_s=self.pre_s, post_s=self.post_s, dof=self.dof,
                              settings=dict(self.settings))  # fmt: skip

    def require(self, pads: Sequence[str] = (), styles: Sequence[str] = (), source: str = "demonstrations") -> None:
        """Raise :class:`DemoDataError` naming what is missing if any of ``pads`` / ``styles`` is absent."""
        missing_pads = [p for p in pads if p not in self.positions]
        if missing_pads:
            raise DemoDataError(
                f"{source}: no demonstrations for pad(s) {missing_pads} (it has {list(self.pads)}); "
                f"{REGENERATE_HINT} for a kit with those pads"
            )
        missing_styles = [s for s in styles if s not in self.styles]
        if missing_styles:
            raise DemoDataError(
                f"{source}: no demonstrations for style(s) {missing_styles} (it has {list(self.styles)}); "
                f"{REGENERATE_HINT}"
            )

    # ---- validation ----------------------------------------------------------------------------------------

    def validate(self, source: str = "Demonstrations") -> None:
        """Check shapes, finiteness, >= 2 demos per style and identical pads/styles in every field.

        Raises :class:`DemoDataError` whose message names ``source``, the offending array and the fix.
        """
        fix = REGENERATE_HINT
        if self.dof not in (4, 7):
            raise DemoDataError(f"{source}: dof must be 4 or 7, got {self.dof}; {fix}")
        t = self.times
        if t.ndim != 1 or t.shape[0] < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
            raise DemoDataError(
                f"{source}: array 'times' must be a strictly increasing finite 1-D array with >= 2 entries, "
                f"got shape {t.shape}; {fix}"
            )
        if abs(t[0] + self.pre_s) > 1e-6 or abs(t[-1] - self.post_s) > 1e-6:
            raise DemoDataError(
                f"{source}: array 'times' spans [{t[0]:.4f}, {t[-1]:.4f}] s but the window is "
                f"[{-self.pre_s:.4f}, {self.post_s:.4f}] s (pre_s, post_s); {fix}"
            )
        if not self.positions:
            raise DemoDataError(f"{source}: contains no pads; {fix}")
        pads = list(self.positions)
        styles = list(next(iter(self.positions.values())))
        if not styles:
            raise DemoDataError(f"{source}: pad {pads[0]!r} has no styles; {fix}")
        for name in FIELDS_3D + FIELDS_1D:
            value = getattr(self, name)
            if list(value) != pads:
                raise DemoDataError(
                    f"{source}: '{name}' has pads {list(value)} but 'positions' has {pads}: missing pad(s) "
                    f"{sorted(set(pads) ^ set(value))}; {fix}"
                )
            for pad in pads:
                if list(value[pad]) != styles:
                    raise DemoDataError(
                        f"{source}: '{name}' of pad {pad!r} has styles {list(value[pad])}, expected {styles} "
                        f"(every pad needs every style); {fix}"
                    )
        n_t = t.shape[0]
        for pad in pads:
            for style in styles:
                key = f"{pad}/{style}"
                pos = self.positions[pad][style]
                n = pos.shape[0] if pos.ndim >= 1 else 0
                if pos.ndim != 3 or pos.shape[1:] != (n_t, self.dof):
                    raise DemoDataError(
                        f"{source}: array '{key}/positions' has shape {pos.shape}, expected (N, {n_t}, {self.dof}) "
                        f"(demos, len(times), dof); {fix}"
                    )
                if n < 2:
                    raise DemoDataError(
                        f"{source}: array '{key}/positions' has {n} demonstration(s); a ProMP needs at least 2 "
                        f"per style; {fix} --per-style 10"
                    )
                vel = self.velocities[pad][style]
                if vel.shape != pos.shape:
                    raise DemoDataError(
                        f"{source}: array '{key}/velocities' has shape {vel.shape}, expected {pos.shape} "
                        f"(same as positions); {fix}"
                    )
                for name in FIELDS_1D:
                    arr = getattr(self, name)[pad][style]
                    if arr.shape != (n,):
                        raise DemoDataError(
                            f"{source}: array '{key}/{name}' has shape {arr.shape}, expected ({n},) (one value per "
                            f"demonstration); {fix}"
                        )
                for name in FIELDS_3D + FIELDS_1D:
                    arr = getattr(self, name)[pad][style]
                    bad = ~np.isfinite(arr)
                    if bad.any():
                        demo = int(np.argwhere(bad)[0][0])
                        raise DemoDataError(
                            f"{source}: array '{key}/{name}' contains {int(bad.sum())} NaN/inf value(s) (first in "
                            f"demonstration {demo}); {fix}"
                        )

    # ---- summaries -----------------------------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """Per pad and style: number of demos, impact speed and contact-time error statistics."""
        out: dict[str, Any] = {}
        for pad in self.pads:
            out[pad] = {}
            for style in self.styles:
                v = self.impact_speeds[pad][style]
                e = self.contact_errors[pad][style]
                r = e - self.timing_jitter[pad][style]
                out[pad][style] = {
                    "n": int(v.shape[0]),
                    "impact_speed_mean": float(v.mean()),
                    "impact_speed_std": float(v.std()),
                    "contact_error_abs_max_ms": float(np.abs(e).max() * 1e3),
                    "contact_error_rms_ms": float(np.sqrt(np.mean(e**2)) * 1e3),
                    "calibration_residual_abs_max_ms": float(np.abs(r).max() * 1e3),
                }
        return out

    # ---- persistence ---------------------------------------------------------------------------------------

    def _meta(self) -> dict[str, Any]:
        return {
            "pads": list(self.pads),
            "styles": list(self.styles),
            "dof": self.dof,
            "pre_s": self.pre_s,
            "post_s": self.post_s,
            "settings": self.settings,
        }

    def save(self, path: str | os.PathLike[str]) -> tuple[Path, Path]:
        """Write ``path`` (compressed ``.npz``) and its JSON sidecar ``path.with_suffix('.json')``.

        Returns both paths. Positions and velocities are stored as float32 (half the size; generated data is
        already rounded to float32, so fits from a loaded file equal fits from the in-memory data).
        """
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"demonstrations are saved as .npz, got {path}")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {"times": self.times}
        for name in FIELDS_3D + FIELDS_1D:
            for pad, per in getattr(self, name).items():
                for style, arr in per.items():
                    dtype = np.float32 if name in FIELDS_3D else np.float64
                    arrays[f"{pad}/{style}/{name}"] = np.asarray(arr, dtype=dtype)
        meta = self._meta()
        arrays["meta"] = np.array(json.dumps(meta))
        FORMAT.save_npz(arrays, path)
        sidecar = path.with_suffix(".json")
        info = {**FORMAT.header(), **meta, "file": path.name, "summary": self.summary()}
        atomic_write_text(sidecar, json.dumps(info, indent=2) + "\n")
        return path, sidecar


def load_demonstrations(
    path: str | os.PathLike[str], pads: Sequence[str] | None = None, styles: Sequence[str] | None = None
) -> Demonstrations:
    """Read a file written by :meth:`Demonstrations.save` and validate it.

    ``pads`` / ``styles``, if given, must all be present (e.g. the pads of the kit being played). Raises
    ``FileNotFoundError`` for a missing file and :class:`DemoDataError` for unusable content; both messages
    name the file, the offending array and how to regenerate the data.
    """
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise FileNotFoundError(f"demonstration file {src} does not exist; {REGENERATE_HINT}")
    npz = FORMAT.load_npz(path)  # unreadable, another format or version: one DemoDataError line
    files = set(npz)
    if "meta" not in files:
        raise DemoDataError(f"{src}: array 'meta' is missing, so this is not a demonstrations file; {REGENERATE_HINT}")
    try:
        meta = json.loads(str(npz["meta"][()]))
    except (ValueError, TypeError) as exc:
        raise DemoDataError(f"{src}: array 'meta' is not valid JSON ({exc}); {REGENERATE_HINT}") from exc
    if not isinstance(meta, dict):
        raise DemoDataError(f"{src}: array 'meta' is not a JSON object; {REGENERATE_HINT}")
    file_pads, file_styles = list(meta.get("pads", [])), list(meta.get("styles", []))
    if not file_pads or not file_styles:
        raise DemoDataError(f"{src}: array 'meta' lists no pads or no styles; {REGENERATE_HINT}")
    if "times" not in files:
        raise DemoDataError(f"{src}: array 'times' is missing; {REGENERATE_HINT}")
    data: dict[str, dict[str, dict[str, np.ndarray]]] = {name: {} for name in FIELDS_3D + FIELDS_1D}
    for name in FIELDS_3D + FIELDS_1D:
        for pad in file_pads:
            data[name][pad] = {}
            for style in file_styles:
                key = f"{pad}/{style}/{name}"
                if key not in files:
                    raise DemoDataError(
                        f"{src}: array '{key}' is missing (pad {pad!r}, style {style!r} are listed in 'meta'); "
                        f"{REGENERATE_HINT}"
                    )
                data[name][pad][style] = npz[key]
    times = npz["times"]
    try:
        demos = Demonstrations(
            **data, times=times, pre_s=float(meta["pre_s"]), post_s=float(meta["post_s"]), dof=int(meta["dof"]),
            settings=dict(meta.get("settings", {})),
        )  # fmt: skip
    except DemoDataError as exc:
        raise DemoDataError(str(exc).replace("Demonstrations:", f"{src}:", 1)) from None
    demos.require(pads or (), styles or (), source=src)
    return demos
