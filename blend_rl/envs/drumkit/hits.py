"""Hit (onset) detection from MuJoCo contacts, the simulated counterpart of the e-drum kit's trigger signal.

:class:`HitDetector` is fed after every physics step and reports *onsets*: the first stick-tip/pad contact
after at least ``refractory_s`` (30 ms by default) without contact on that pad. Contacts closer together
than that on one pad (the stick bouncing on a springy head, or resting on it) belong to the same hit, as
with a real drum trigger's retrigger mask time.

Impact speed is the component of the tip's velocity *into the pad* along the contact normal at the first
contact (``mj_objectVelocity`` of the tip geom, world frame). After ``mj_step`` the contact list and the
body velocities (``cvel``) both belong to the state *before* that step's integration, so this is the
approach speed before the contact force has acted. It maps to a MIDI-like velocity by
:func:`speed_to_velocity` (documented there).

Hits can be written to / read from a CSV file with header exactly ``time_s,pad,velocity``.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from blend_rl.envs.drumkit.config import DEFAULT_SPEED_RANGE

__all__ = [
    "DEFAULT_SPEED_RANGE",
    "Hit",
    "HitDetector",
    "read_hits_csv",
    "speed_to_velocity",
    "velocity_to_speed",
    "write_hits_csv",
]


_CSV_HEADER = ("time_s", "pad", "velocity")


@dataclass(frozen=True)
class Hit:
    """One detected onset: ``time_s`` (caller's clock), ``pad`` name, MIDI ``velocity`` 1-127, ``speed`` m/s.

    ``speed`` is the impact speed into the pad (NaN for hits read back from a CSV, which does not store it).
    """

    time_s: float
    pad: str
    velocity: int
    speed: float = math.nan


def speed_to_velocity(speed: float, speed_range: tuple[float, float] = DEFAULT_SPEED_RANGE, gamma: float = 1.0) -> int:
    """Monotone map of impact speed [m/s] to MIDI velocity 1-127.

    ``velocity = round(1 + 126 * u ** gamma)`` with ``u = clip((speed - lo) / (hi - lo), 0, 1)`` and
    ``(lo, hi) = speed_range``: ``lo`` and anything slower -> 1, ``hi`` and anything faster -> 127, linear in
    between for ``gamma = 1`` (``gamma < 1`` spreads soft hits over more velocity values). Non-decreasing.
    """
    lo, hi = speed_range
    u = min(max((float(speed) - lo) / (hi - lo), 0.0), 1.0)
    return int(round(1.0 + 126.0 * u**gamma))


def velocity_to_speed(
    velocity: float, speed_range: tuple[float, float] = DEFAULT_SPEED_RANGE, gamma: float = 1.0
) -> float:
    """Inverse of :func:`speed_to_velocity` on 1-127 (the impact speed a target velocity asks for)."""
    lo, hi = speed_range
    u = min(max((float(velocity) - 1.0) / 126.0, 0.0), 1.0) ** (1.0 / gamma)
    return lo + u * (hi - lo)


class HitDetector:
    """Detects tip-pad onsets from ``mjData`` contacts, fed once per physics step.

    Args:
        pad_geom_ids: ``{pad name: geom id}`` of the striking geoms (:func:`~.wam.pad_geom_ids`).
        tip_geom_id: geom id of the stick tip (:func:`~.wam.tip_geom_id`).
        refractory_s: a contact at time ``t`` is an onset iff the tip touched that pad at no sampled time
            in ``(t - refractory_s, t)`` (i.e. ``t - t_last_contact >= refractory_s``). 30 ms default.
        speed_range, gamma: the speed -> velocity map (:func:`speed_to_velocity`).
        model: the ``MjModel``; taken from ``data.model`` when None.

    Call :meth:`step` after each ``mj_step`` with the time of the state the contacts belong to (the time
    *before* the step, in whatever clock the caller reports in). :meth:`reset` forgets all history.
    """

    def __init__(
        self,
        pad_geom_ids: Mapping[str, int],
        tip_geom_id: int,
        refractory_s: float = 0.030,
        speed_range: tuple[float, float] = DEFAULT_SPEED_RANGE,
        gamma: float = 1.0,
        model: mujoco.MjModel | None = None,
    ) -> None:
        if not pad_geom_ids:
            raise ValueError("pad_geom_ids is empty: give at least one {pad name: geom id}")
        if refractory_s < 0:
            raise ValueError(f"refractory_s must be >= 0, got {refractory_s!r}")
        lo, hi = (float(s) for s in speed_range)
        if not 0.0 <= lo < hi:
            raise ValueError(f"speed_range must be 0 <= low < high [m/s], got {speed_range!r}")
        if not gamma > 0:
            raise ValueError(f"gamma must be > 0, got {gamma!r}")
        self.pad_geom_ids = dict(pad_geom_ids)
        self._geom_to_pad = {int(g): p for p, g in self.pad_geom_ids.items()}
        self.tip_geom_id = int(tip_geom_id)
        self.refractory_s = float(refractory_s)
        self.speed_range = (lo, hi)
        self.gamma = float(gamma)
        self.model = model
        self._vel = np.zeros(6)
        self._last_contact: dict[str, float] = {}
        self.hits: list[Hit] = []  # every onset since the last reset

    def reset(self) -> None:
        """Forget contact history and recorded hits (call at episode start)."""
        self._last_contact.clear()
        self.hits = []

    def velocity_of(self, speed: float) -> int:
        """MIDI velocity of an impact speed with this detector's map."""
        return speed_to_velocity(speed, self.speed_range, self.gamma)

    def step(self, data: mujoco.MjData, time_s: float) -> list[Hit]:
        """Process the contacts in ``data`` observed at ``time_s``; return the new onsets (often empty)."""
        if data.ncon == 0:  # fast path: nothing touches anything
            return []
        contact = data.contact
        g1 = contact.geom1
        g2 = contact.geom2
        tip = self.tip_geom_id
        new: list[Hit] = []
        seen: set[str] = set()
        for i in range(len(g1)):
            a, b = int(g1[i]), int(g2[i])
            if a == tip:
                pad, sign = self._geom_to_pad.get(b), 1.0  # normal points from geom1 (tip) into the pad
            elif b == tip:
                pad, sign = self._geom_to_pad.get(a), -1.0  # normal points from the pad to the tip
            else:
                continue
            if pad is None or pad in seen:
                continue
            seen.add(pad)
            last = self._last_contact.get(pad)
            self._last_contact[pad] = time_s
            if last is not None and time_s - last < self.refractory_s - 1e-9:
                continue
            model = self.model if self.model is not None else data.model
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_GEOM, tip, self._vel, 0)
            normal = contact.frame[i, :3]
            speed = max(0.0, sign * float(self._vel[3:] @ normal))
            hit = Hit(float(time_s), pad, self.velocity_of(speed), speed)
            new.append(hit)
        if new:
            self.hits.extend(new)
        return new


def write_hits_csv(path: str | os.PathLike[str], hits: Iterable[Hit]) -> None:
    """Write hits as CSV with header exactly ``time_s,pad,velocity`` (times with microsecond precision)."""
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(_CSV_HEADER)
        for h in hits:
            writer.writerow((f"{h.time_s:.6f}", h.pad, int(h.velocity)))


def read_hits_csv(path: str | os.PathLike[str]) -> list[Hit]:
    """Read a file written by :func:`write_hits_csv` (``speed`` is NaN: the file does not store it)."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != _CSV_HEADER:
            raise ValueError(f"{path}: expected header {','.join(_CSV_HEADER)!r}, got {header!r}")
        hits = []
        for lineno, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != 3:
                raise ValueError(f"{path}:{lineno}: expected 3 fields time_s,pad,velocity, got {row!r}")
            try:
                hits.append(Hit(float(row[0]), row[1], int(row[2])))
            except ValueError as exc:
                raise ValueError(f"{path}:{lineno}: bad hit row {row!r}: {exc}") from exc
    return hits
