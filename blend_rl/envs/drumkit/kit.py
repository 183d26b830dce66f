"""The drum kit a scene holds: :class:`PadSpec` (one pad), :class:`KitSpec` (arm version, drumstick, pads, contact
softness; checked on construction) and the default kits."""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from blend_rl.envs.drumkit.robot import TIMESTEP, TIP_RADIUS

__all__ = ["DEFAULT_PADS", "FOUR_PAD_KIT", "KitSpec", "PadSpec"]

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


# --- Configuration -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class PadSpec:
    """One drum pad: a flat cylinder whose *striking surface* centre is at ``pos`` (arm base frame, m).

    ``radius`` and ``thickness`` in metres; the pad extends from ``pos[2] - thickness`` to ``pos[2]``.
    ``pos`` also accepts a list (e.g. from a YAML config).
    """

    name: str
    pos: tuple[float, float, float]
    radius: float = 0.1
    thickness: float = 0.02

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise ValueError(
                f"pad name {self.name!r} is not usable as a MuJoCo name: use a letter followed by "
                "letters, digits or underscores, e.g. 'snare' or 'tom_2'"
            )
        try:
            pos = tuple(float(x) for x in self.pos)
        except (TypeError, ValueError):
            pos = ()
        if len(pos) != 3 or not all(math.isfinite(x) for x in pos):
            raise ValueError(f"pad {self.name!r}: pos must be three finite numbers (x, y, z), got {self.pos!r}")
        object.__setattr__(self, "pos", pos)
        for attr in ("radius", "thickness"):
            value = float(getattr(self, attr))
            if not value > 0:
                raise ValueError(f"pad {self.name!r}: {attr} must be > 0 metres, got {value!r}")
            object.__setattr__(self, attr, value)


#: Default two-pad kit. Positions checked with the DH model: both the 4- and the 7-DoF arm reach each
#: surface centre, and 0.12 m above it, with all joints well inside their limits (J2 0.25-0.9,
#: J4 1.8-2.3 rad).
DEFAULT_PADS: tuple[PadSpec, ...] = (
    PadSpec("snare", (0.60, 0.15, -0.35), radius=0.12, thickness=0.02),
    PadSpec("tom", (0.60, -0.20, -0.25), radius=0.10, thickness=0.02),
)
#: A four-pad kit (snare, tom, floor tom, hi-hat), checked for reach like :data:`DEFAULT_PADS`.
FOUR_PAD_KIT: tuple[PadSpec, ...] = DEFAULT_PADS + (
    PadSpec("floor_tom", (0.45, -0.45, -0.40), radius=0.12, thickness=0.02),
    PadSpec("hihat", (0.45, 0.45, -0.20), radius=0.10, thickness=0.02),
)


def _as_pad(p) -> PadSpec:
    if isinstance(p, PadSpec):
        return p
    if isinstance(p, Mapping):
        return PadSpec(**p)
    raise ValueError(f"each pad must be a PadSpec or a mapping with name/pos/radius/thickness, got {p!r}")


@dataclass(frozen=True)
class KitSpec:
    """The whole scene: arm version, drumstick and pads.

    Attributes:
        pads: 1 to 4 pads with unique names (PadSpecs or mappings, e.g. from Hydra config).
        dof: 7 (full WAM) or 4 (WAM without wrist; the stick mounts 0.35 m beyond joint 4).
        stick_length: distance from the mount to the tip centre [m].
        shoulder_height: height of the shoulder (world origin) above the floor [m].
        contact_solref: MuJoCo ``solref`` (time constant [s], damping ratio) of tip contacts; a damping
            ratio < 1 makes the contact springy so the stick bounces. The time constant must be at least
            two timesteps (MuJoCo clamps it otherwise).
    """

    pads: tuple[PadSpec, ...] = DEFAULT_PADS
    dof: int = 7
    stick_length: float = 0.4
    shoulder_height: float = 1.0
    contact_solref: tuple[float, float] = (0.005, 0.25)

    def __post_init__(self) -> None:
        if isinstance(self.dof, bool) or not isinstance(self.dof, numbers.Integral) or self.dof not in (4, 7):
            raise ValueError(f"dof must be 4 or 7 (the two Barrett WAM versions), got {self.dof!r}")
        object.__setattr__(self, "dof", int(self.dof))  # numpy ints from configs -> plain int for names
        if isinstance(self.pads, (PadSpec, Mapping, str)) or not isinstance(self.pads, Sequence):
            raise ValueError(f"pads must be a sequence of 1 to 4 PadSpecs, got {self.pads!r}")
        pads = tuple(_as_pad(p) for p in self.pads)
        if not 1 <= len(pads) <= 4:
            raise ValueError(
                f"a kit needs 1 to 4 pads, got {len(pads)}: "
                + ("add at least one PadSpec" if not pads else "drop pads until at most 4 remain")
            )
        names = [p.name for p in pads]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"pad names must be unique, {dupes} used more than once: rename the duplicates")
        for i, p in enumerate(pads):
            for q in pads[i + 1 :]:
                overlap_z = p.pos[2] - p.thickness < q.pos[2] and q.pos[2] - q.thickness < p.pos[2]
                gap = math.hypot(p.pos[0] - q.pos[0], p.pos[1] - q.pos[1]) - p.radius - q.radius
                if overlap_z and gap < 0:
                    raise ValueError(
                        f"pads {p.name!r} and {q.name!r} intersect ({-gap:.3f} m overlap): move them apart "
                        "or make them smaller"
                    )
        object.__setattr__(self, "pads", pads)
        for attr in ("stick_length", "shoulder_height"):
            value = float(getattr(self, attr))
            if not value > 0:
                raise ValueError(f"{attr} must be > 0 metres, got {value!r}")
            object.__setattr__(self, attr, value)
        for p in pads:
            if p.pos[2] - p.thickness <= -self.shoulder_height:
                raise ValueError(
                    f"pad {p.name!r} reaches down to z = {p.pos[2] - p.thickness:.3f} m, at or below the floor "
                    f"(z = {-self.shoulder_height:.3f} m in the arm base frame): raise the pad or the shoulder_height"
                )
        if self.stick_length <= 2 * TIP_RADIUS:
            raise ValueError(f"stick_length must exceed the tip diameter {2 * TIP_RADIUS} m")
        solref = tuple(float(x) for x in self.contact_solref)
        if len(solref) != 2 or solref[0] < 2 * TIMESTEP or solref[1] <= 0:
            raise ValueError(
                f"contact_solref must be (timeconst >= {2 * TIMESTEP} s, dampratio > 0), got {self.contact_solref!r}"
            )
        object.__setattr__(self, "contact_solref", solref)

    @property
    def pad_names(self) -> tuple[str, ...]:
        """Pad names in kit order."""
        return tuple(p.name for p in self.pads)
