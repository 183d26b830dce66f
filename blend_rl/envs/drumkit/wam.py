"""MJCF builder: a Barrett WAM (4- or 7-DoF) holding a drumstick, and a kit of up to four drum pads.

Everything is generated here from primitive geoms (capsules, cylinders, boxes, spheres) and the
published kinematics; no mesh or other asset is copied from anywhere.

Frames
------
The MuJoCo world frame *is* the arm base frame (DH frame 0): origin at the shoulder, where the J1 and
J2 axes intersect, z up, +x "in front of the robot" (towards the pads). The floor lies at
``z = -kit.shoulder_height``. Link bodies are nested so that body ``wam_link<i>`` has its origin on
DH frame ``i - 1`` with its hinge about the local z axis; the constant part of DH row ``i``,
``Tz(d_i) Tx(a_i) Rx(alpha_i)``, is the pos/quat of the child body, computed from
:data:`~blend_rl.envs.drumkit.kinematics.DH_ROWS` (never typed by hand). With joint angles equal to
DH angles (no offsets) the world pose of site ``stick_mount`` equals
:func:`~blend_rl.envs.drumkit.kinematics.forward_kinematics`.

The drumstick is a rigid body welded at the tool frame and points along the tool frame's +z axis;
geom and site ``stick_tip`` sit at its tip, ``kit.stick_length`` from the mount.

Contacts
--------
Only the stick tip collides: the arm links and the stick shaft are visual (``contype = conaffinity =
0``), the pads and the floor accept contacts (``conaffinity = 1``) but do not start them
(``contype = 0``), and the tip starts them (``contype = 1``, ``conaffinity = 0``). So the only
contacts MuJoCo ever creates are tip-pad and tip-floor, which keeps collision detection nearly free
and avoids spurious self-collisions of the coarse primitive links. Tip-pad contacts are soft and
under-damped (``kit.contact_solref``) so the stick rebounds off a pad a little, like off a drum head.
"""

from __future__ import annotations

import math
import numbers
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from blend_rl.envs.drumkit.kinematics import DH_ROWS, JOINT_LIMITS, TOOL_D_4DOF, joint_limits, tip_ik

__all__ = [
    "ARMATURE",
    "BASE_MASS",
    "DEFAULT_PADS",
    "FORCE_LIMITS",
    "FOUR_PAD_KIT",
    "KP",
    "KV",
    "KitSpec",
    "LINK_MASSES_4DOF",
    "LINK_MASSES_7DOF",
    "PadSpec",
    "READY_POSTURE_4DOF",
    "READY_POSTURE_7DOF",
    "STICK_MASS",
    "TIMESTEP",
    "TIP_RADIUS",
    "actuator_names",
    "build_mjcf",
    "build_model",
    "joint_limits",
    "joint_names",
    "link_body_ids",
    "link_body_names",
    "link_masses",
    "model_dof",
    "mount_site_id",
    "pad_geom_ids",
    "pad_site_ids",
    "ready_posture",
    "strike_postures",
    "tip_geom_id",
    "tip_site_id",
]

TIMESTEP = 0.001  # 1 ms: fast enough for stiff position servos and short stick-pad impacts

# --- Inertial data ---------------------------------------------------------------------------------
# Link masses [kg] from libbarrett's WAM configuration (wam7*.conf / wam4.conf "dynamics" section,
# which reproduces Barrett's WAM inertial specification). Link 4 differs between the arms: on the
# 7-DoF arm it carries the wrist's motors (2.400 kg), on the 4-DoF arm it is the elbow plus the
# "blank" outer link (1.065 kg). The base does not move, so its mass only matters for reporting.
BASE_MASS = 9.97059584
LINK_MASSES_7DOF: tuple[float, ...] = (
    10.76768767,  # link 1: shoulder yaw housing (carries the J2-J4 motors)
    3.87493756,  # link 2: shoulder pitch
    1.80228141,  # link 3: upper arm
    2.40016804,  # link 4: elbow + forearm with wrist motors
    0.12376019,  # link 5: wrist yaw
    0.41797364,  # link 6: wrist pitch
    0.06864753,  # link 7: wrist palm / tool plate
)
LINK_MASSES_4DOF: tuple[float, ...] = (10.76768767, 3.87493756, 1.80228141, 1.06513649)

# Reflected motor + cable-drive inertia [kg m^2] added as joint armature. J1, J2, J4: 0.205, 0.094,
# 0.094 are the reflected drive inertias published with Barrett's 4-DoF dynamic model; J3 shares
# J2's drive size; the wrist values are order-of-magnitude estimates (small motors, low ratios).
# Besides realism, armature keeps the light wrist links well conditioned for the stiff servos at 1 ms.
ARMATURE: tuple[float, ...] = (0.205, 0.094, 0.094, 0.094, 0.01, 0.01, 0.002)

# --- Servo gains -------------------------------------------------------------------------------------
# kp [Nm/rad]: libbarrett's default joint-position PID gains for the WAM (900, 2500, 600, 500 for the
# shoulder/elbow; its wrist values 50, 50, 8). They are stiff enough that gravity sag stays < 0.02 rad.
KP: tuple[float, ...] = (900.0, 2500.0, 600.0, 500.0, 50.0, 50.0, 8.0)
# kv [Nm s/rad]: *not* libbarrett's kd (the real arm has large joint friction that the sim lacks, so
# those would ring here). Chosen as ~critical damping, 2 sqrt(kp * M_ii), with M_ii the joint-space
# inertia (armature included) of the 7-DoF arm at READY_POSTURE_7DOF. Elsewhere the damping ratio stays
# within ~0.7 (J1, arm outstretched) to ~1.4 (4-DoF arm, lighter). implicitfast integrates this damping
# implicitly, so it cannot destabilise the 1 ms step.
KV: tuple[float, ...] = (60.0, 120.0, 24.0, 20.0, 1.5, 1.7, 0.25)
# Torque limits [Nm] (actuator forcerange). Barrett quotes peak torques of a few tens of Nm for J1-J4
# and 5-10 Nm for the wrist; libbarrett's own demo PID clamps at 25, 20, 15, 15, 5, 5, 5 Nm, which is
# conservative. J2 needs ~30 Nm to hold the outstretched arm against gravity, hence 60.
FORCE_LIMITS: tuple[float, ...] = (60.0, 60.0, 45.0, 30.0, 10.0, 10.0, 5.0)

#: A relaxed drumming posture (elbow bent, stick pointing down-forward, tip ~0.6 m in front of and
#: ~0.25 m below the shoulder), also stored as the model keyframe ``ready``.
READY_POSTURE_7DOF: tuple[float, ...] = (0.0, 0.6, 0.0, 1.9, 0.0, 0.55, 0.0)
READY_POSTURE_4DOF: tuple[float, ...] = (0.0, 0.5, 0.0, 2.25)

# Drumstick: a 5A hickory stick weighs ~45 g and is ~14 mm thick.
STICK_MASS = 0.045
STICK_RADIUS = 0.007
TIP_RADIUS = 0.012  # larger than a real bead so a 1 ms step never tunnels through a 2 cm pad
TIP_MASS = 0.005

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def _fmt(*xs: float) -> str:
    # Full precision: MuJoCo's site pose must match the numpy DH chain to ~1e-12, not to 6 digits.
    return " ".join(repr(float(x)) for x in xs)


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


# --- Names and constants -------------------------------------------------------------------------------


def joint_names(dof: int = 7) -> tuple[str, ...]:
    """Hinge names ``wam_j1 .. wam_j<dof>`` in joint order (= qpos order)."""
    _check_dof(dof)
    return tuple(f"wam_j{i}" for i in range(1, dof + 1))


def actuator_names(dof: int = 7) -> tuple[str, ...]:
    """Position-actuator names ``wam_a1 ..`` (ctrl order = joint order)."""
    _check_dof(dof)
    return tuple(f"wam_a{i}" for i in range(1, dof + 1))


def link_body_names(dof: int = 7) -> tuple[str, ...]:
    """Names of the moving link bodies ``wam_link1 ..`` (the stick body ``stick`` is separate)."""
    _check_dof(dof)
    return tuple(f"wam_link{i}" for i in range(1, dof + 1))


def link_masses(dof: int = 7) -> tuple[float, ...]:
    """Configured masses of the moving links [kg] (libbarrett values; see module constants)."""
    _check_dof(dof)
    return LINK_MASSES_7DOF if dof == 7 else LINK_MASSES_4DOF


def ready_posture(dof: int = 7) -> np.ndarray:
    """The ``ready`` keyframe posture (rad)."""
    _check_dof(dof)
    return np.array(READY_POSTURE_7DOF if dof == 7 else READY_POSTURE_4DOF)


def _check_dof(dof: int) -> None:
    if dof not in (4, 7):
        raise ValueError(f"dof must be 4 or 7 (the two Barrett WAM versions), got {dof!r}")


# --- Geometry helpers ------------------------------------------------------------------------------------


def _rx(alpha: float) -> np.ndarray:
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _row_offset(row: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(translation, rotation) of ``Tz(d) Tx(a) Rx(alpha)``: DH frame i in the frame of joint i's body."""
    a, alpha, d = row
    return np.array([a, 0.0, d]), _rx(alpha)


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


class _Body:
    """Collects one link's geoms; tracks their volumes so a link mass can be spread by volume."""

    def __init__(self, el: ET.Element, offset: tuple[np.ndarray, np.ndarray] | None = None):
        self.el = el
        # Optional (p, R): lets geoms be written in the *next* DH frame's coordinates, which is where the
        # link's shape is simplest to describe (e.g. the upper arm runs along z of frame 2).
        self.offset = offset
        self.geoms: list[tuple[ET.Element, float]] = []

    def _pt(self, p, next_frame: bool) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        if next_frame:
            t, R = self.offset
            return t + R @ p
        return p

    def tube(self, kind: str, a, b, r: float, next_frame: bool = False, **attrs) -> None:
        pa, pb = self._pt(a, next_frame), self._pt(b, next_frame)
        h = float(np.linalg.norm(pb - pa))
        vol = math.pi * r * r * h + (4.0 / 3.0 * math.pi * r**3 if kind == "capsule" else 0.0)
        el = ET.SubElement(self.el, "geom", type=kind, fromto=_fmt(*pa, *pb), size=_fmt(r), **attrs)
        self.geoms.append((el, vol))

    def sphere(self, c, r: float, next_frame: bool = False, **attrs) -> None:
        el = ET.SubElement(self.el, "geom", type="sphere", pos=_fmt(*self._pt(c, next_frame)), size=_fmt(r), **attrs)
        self.geoms.append((el, 4.0 / 3.0 * math.pi * r**3))

    def box(self, c, half, **attrs) -> None:
        el = ET.SubElement(self.el, "geom", type="box", pos=_fmt(*c), size=_fmt(*half), **attrs)
        self.geoms.append((el, 8.0 * half[0] * half[1] * half[2]))

    def assign_mass(self, mass: float) -> None:
        # Per-geom masses (shares of the libbarrett link mass, by volume) let MuJoCo derive a consistent
        # COM and inertia tensor from the shapes while the body mass stays exactly the configured value.
        total = sum(v for _, v in self.geoms)
        for el, v in self.geoms:
            el.set("mass", _fmt(mass * v / total))


def _link_geoms(i: int, body: _Body, dof: int) -> None:
    """Primitive shapes of link ``i`` (1-based), sized after the WAM's outline drawings (roughly)."""
    if i == 1:  # shoulder yaw turret below the shoulder, and the yoke holding the J2 axis (local y)
        body.tube("cylinder", (0, 0, -0.24), (0, 0, -0.10), 0.11)
        body.box((-0.06, 0, -0.10), (0.10, 0.08, 0.05))  # motor housing behind the yaw axis
        body.tube("cylinder", (0, -0.09, 0), (0, 0.09, 0), 0.075)
    elif i == 2:  # shoulder pitch hub (on the J2 axis = local z) and the root of the upper arm
        body.tube("cylinder", (0, 0, -0.07), (0, 0, 0.07), 0.07)
        body.tube("cylinder", (0, 0, 0.0), (0, 0, 0.16), 0.055, next_frame=True)
    elif i == 3:  # upper arm along the J3 axis, and the elbow knuckle at the end of it
        body.tube("capsule", (0, 0, 0.16), (0, 0, 0.48), 0.045)
        body.tube("capsule", (0, 0, 0.48), (0.045, 0, 0.55), 0.04)
    elif i == 4:  # elbow on the J4 axis, then the forearm along z of DH frame 4
        body.tube("cylinder", (0, 0, -0.045), (0, 0, 0.045), 0.048)
        body.tube("capsule", (0, 0, 0), (0.0, 0, 0.06), 0.04, next_frame=True)
        if dof == 7:
            body.tube("cylinder", (0, 0, 0.06), (0, 0, 0.24), 0.045, next_frame=True)
        else:  # 4-DoF "blank" outer link ending in the tool plate at TOOL_D_4DOF
            body.tube("cylinder", (0, 0, 0.06), (0, 0, TOOL_D_4DOF - 0.01), 0.04, next_frame=True)
            body.tube("cylinder", (0, 0, TOOL_D_4DOF - 0.01), (0, 0, TOOL_D_4DOF), 0.045, next_frame=True)
    elif i == 5:  # wrist yaw: the drum-shaped base of the wrist at the end of the forearm
        body.tube("cylinder", (0, 0, 0.24), (0, 0, 0.27), 0.045)
    elif i == 6:  # wrist pitch knuckle around the J6 axis (local z), at the wrist centre
        body.tube("cylinder", (0, 0, -0.035), (0, 0, 0.035), 0.035)
        body.tube("cylinder", (0, 0, 0.0), (0, 0, 0.03), 0.03, next_frame=True)
    elif i == 7:  # palm / tool plate, ending exactly at the DH tool frame
        body.tube("cylinder", (0, 0, 0.03), (0, 0, 0.06), 0.032)


# --- MJCF ------------------------------------------------------------------------------------------------


def _look_at(pos, target) -> str:
    """``xyaxes`` of a camera at ``pos`` looking at ``target`` (MuJoCo cameras look along their -z)."""
    f = np.asarray(target, float) - np.asarray(pos, float)
    f /= np.linalg.norm(f)
    x = np.cross(f, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(-f, x)
    return _fmt(*x, *y)


def build_mjcf(kit: KitSpec | None = None) -> str:
    """MJCF XML of the arm, drumstick, pads, floor, light and camera ``side`` for ``kit``."""
    kit = KitSpec() if kit is None else kit
    dof = kit.dof
    root = ET.Element("mujoco", model=f"wam{dof}_drumkit")
    # Radians everywhere (MJCF defaults to degrees); autolimits: a range means the joint is limited.
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=_fmt(TIMESTEP), gravity="0 0 -9.81", integrator="implicitfast")
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth="640", offheight="480")
    ET.SubElement(visual, "quality", shadowsize="1024")  # big shadow maps make CPU (osmesa) rendering crawl
    ET.SubElement(visual, "headlight", ambient="0.3 0.3 0.3", diffuse="0.4 0.4 0.4")

    asset = ET.SubElement(root, "asset")
    ET.SubElement(
        asset, "texture", name="grid", type="2d", builtin="checker", width="256", height="256",
        rgb1="0.25 0.27 0.3", rgb2="0.32 0.34 0.38",
    )  # fmt: skip
    ET.SubElement(asset, "material", name="floor", texture="grid", texrepeat="6 6", reflectance="0.05")
    ET.SubElement(asset, "material", name="wam", rgba="0.78 0.78 0.8 1", specular="0.4")
    ET.SubElement(asset, "material", name="wam_dark", rgba="0.2 0.2 0.22 1")
    ET.SubElement(asset, "material", name="stick", rgba="0.86 0.7 0.45 1")
    ET.SubElement(asset, "material", name="pad", rgba="0.15 0.15 0.15 1")
    ET.SubElement(asset, "material", name="pad_rim", rgba="0.8 0.1 0.1 1")

    default = ET.SubElement(root, "default")
    arm_cls = ET.SubElement(default, "default", {"class": "wam"})
    # Links are visual only: no self-collision of the coarse shapes and no arm-pad contacts.
    ET.SubElement(arm_cls, "geom", contype="0", conaffinity="0", material="wam")
    ET.SubElement(arm_cls, "joint", axis="0 0 1")
    solref = _fmt(*kit.contact_solref)
    # Sites are markers only (group 4: hidden in the default viewer).
    ET.SubElement(default, "site", group="4", size="0.01")

    world = ET.SubElement(root, "worldbody")
    ET.SubElement(
        world, "light", name="key", type="directional", pos="0.5 -1.0 2.5", dir="-0.2 0.4 -1",
        diffuse="0.7 0.7 0.7", castshadow="true",
    )  # fmt: skip
    floor_z = -kit.shoulder_height
    ET.SubElement(
        world, "geom", name="floor", type="plane", pos=_fmt(0, 0, floor_z), size="3 3 0.1", material="floor",
        contype="0", conaffinity="1", solref=solref,
    )  # fmt: skip
    # Camera from the robot's right (-y), far enough to frame the whole arm and all pads.
    cam_pos, cam_target = (0.35, -2.6, 0.05), (0.35, 0.0, -0.3)
    ET.SubElement(world, "camera", name="side", pos=_fmt(*cam_pos), xyaxes=_look_at(cam_pos, cam_target), fovy="45")

    # Pedestal: static world geom from the floor to the bottom of the base, no mass.
    base_bottom = -0.346  # Barrett: the shoulder sits 0.346 m above the base's mounting plate
    ET.SubElement(
        world, "geom", name="pedestal", type="cylinder", fromto=_fmt(0, 0, floor_z, 0, 0, base_bottom),
        size="0.12", contype="0", conaffinity="0", material="wam_dark",
    )  # fmt: skip

    for pad in kit.pads:
        x, y, z = pad.pos
        # The geom centre is half a thickness below the striking surface given in the spec.
        ET.SubElement(
            world, "geom", name=f"pad_{pad.name}", type="cylinder", pos=_fmt(x, y, z - pad.thickness / 2),
            size=_fmt(pad.radius, pad.thickness / 2), material="pad", contype="0", conaffinity="1", solref=solref,
        )  # fmt: skip
        # Thin visual rim so pads are easy to tell apart from above in renders.
        ET.SubElement(
            world, "geom", name=f"pad_{pad.name}_rim", type="cylinder",
            pos=_fmt(x, y, z - pad.thickness / 2 - 0.001), size=_fmt(pad.radius + 0.008, pad.thickness / 2),
            material="pad_rim", contype="0", conaffinity="0",
        )  # fmt: skip
        # Visual stand down to the floor, so pads do not appear to float in renders.
        ET.SubElement(
            world, "geom", name=f"pad_{pad.name}_stand", type="cylinder",
            fromto=_fmt(x, y, floor_z, x, y, z - pad.thickness), size="0.012", material="wam_dark",
            contype="0", conaffinity="0",
        )  # fmt: skip
        ET.SubElement(world, "site", name=f"pad_{pad.name}", pos=_fmt(x, y, z))

    base_el = ET.SubElement(world, "body", name="wam_base", childclass="wam")
    base = _Body(base_el)
    base.box((-0.04, 0, -0.30), (0.14, 0.13, 0.046), material="wam_dark")
    base.tube("cylinder", (0, 0, -0.254), (0, 0, -0.24), 0.12, material="wam_dark")
    base.assign_mass(BASE_MASS)

    masses = link_masses(dof)
    parent = base_el
    pos, R = np.zeros(3), np.eye(3)  # frame 0 = world
    names = joint_names(dof)
    links = []
    for i in range(1, dof + 1):
        el = ET.SubElement(parent, "body", name=f"wam_link{i}", pos=_fmt(*pos), quat=_fmt(*_quat(R)))
        lo, hi = JOINT_LIMITS[i - 1]
        ET.SubElement(el, "joint", name=names[i - 1], range=_fmt(lo, hi), armature=_fmt(ARMATURE[i - 1]))
        offset = _row_offset(DH_ROWS[i - 1])
        body = _Body(el, offset)
        _link_geoms(i, body, dof)
        body.assign_mass(masses[i - 1])
        links.append(body)
        parent = el
        pos, R = offset  # the next body sits on DH frame i, expressed in this body's frame

    if dof == 4:
        # 4-DoF tool frame: DH frame 4 followed by Tz(0.35), in place of the wrist.
        pos = pos + R @ np.array([0.0, 0.0, TOOL_D_4DOF])
    stick = ET.SubElement(parent, "body", name="stick", pos=_fmt(*pos), quat=_fmt(*_quat(R)))
    ET.SubElement(stick, "site", name="stick_mount")
    L = kit.stick_length
    ET.SubElement(
        stick, "geom", name="stick_shaft", type="capsule", fromto=_fmt(0, 0, 0, 0, 0, L - TIP_RADIUS),
        size=_fmt(STICK_RADIUS), mass=_fmt(STICK_MASS - TIP_MASS), material="stick", contype="0", conaffinity="0",
    )  # fmt: skip
    ET.SubElement(
        stick, "geom", name="stick_tip", type="sphere", pos=_fmt(0, 0, L), size=_fmt(TIP_RADIUS),
        mass=_fmt(TIP_MASS), material="stick", contype="1", conaffinity="0", condim="3", solref=solref,
    )  # fmt: skip
    ET.SubElement(stick, "site", name="stick_tip", pos=_fmt(0, 0, L))

    actuator = ET.SubElement(root, "actuator")
    for j, (jn, an) in enumerate(zip(names, actuator_names(dof), strict=True)):
        lo, hi = JOINT_LIMITS[j]
        ET.SubElement(
            actuator, "position", name=an, joint=jn, kp=_fmt(KP[j]), kv=_fmt(KV[j]), ctrlrange=_fmt(lo, hi),
            forcerange=_fmt(-FORCE_LIMITS[j], FORCE_LIMITS[j]),
        )  # fmt: skip

    ready = ready_posture(dof)
    keyframe = ET.SubElement(root, "keyframe")
    ET.SubElement(keyframe, "key", name="ready", qpos=_fmt(*ready), ctrl=_fmt(*ready))

    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def build_model(kit: KitSpec | None = None) -> mujoco.MjModel:
    """Compiled :class:`mujoco.MjModel` of :func:`build_mjcf` for ``kit`` (default kit if None)."""
    return mujoco.MjModel.from_xml_string(build_mjcf(kit))


# --- Model look-ups ----------------------------------------------------------------------------------------


def model_dof(model: mujoco.MjModel) -> int:
    """Number of arm joints of a model built here (4 or 7)."""
    return int(model.njnt)


def pad_geom_ids(model: mujoco.MjModel) -> dict[str, int]:
    """``{pad name: geom id}`` of the striking geoms ``pad_<name>``, in kit order."""
    out = {}
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith("pad_") and not name.endswith(("_rim", "_stand")):
            out[name[len("pad_") :]] = g
    return out


def pad_site_ids(model: mujoco.MjModel) -> dict[str, int]:
    """``{pad name: site id}`` of the sites at the pads' striking-surface centres."""
    out = {}
    for s in range(model.nsite):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, s) or ""
        if name.startswith("pad_"):
            out[name[len("pad_") :]] = s
    return out


def tip_geom_id(model: mujoco.MjModel) -> int:
    """Geom id of the stick-tip sphere ``stick_tip`` (the only geom that starts contacts)."""
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "stick_tip")


def tip_site_id(model: mujoco.MjModel) -> int:
    """Site id of ``stick_tip`` (tip centre)."""
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "stick_tip")


def mount_site_id(model: mujoco.MjModel) -> int:
    """Site id of ``stick_mount`` (the DH tool frame)."""
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "stick_mount")


def link_body_ids(model: mujoco.MjModel) -> list[int]:
    """Body ids of the moving links ``wam_link1 ..`` (excluding the stick)."""
    return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in link_body_names(model_dof(model))]


def strike_postures(kit: KitSpec, pad: str, above: float = 0.12, below: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """Two postures for hitting ``pad``: tip ``above`` m over its centre, and tip ``below`` m under it.

    Solved with :func:`~blend_rl.envs.drumkit.kinematics.tip_ik` from the ready posture, moving only
    J1, J2, J4 (and J6 on the 7-DoF arm) so the wrist stays in a natural, unrotated configuration.
    Commanding the second posture from the first makes the position servos drive the tip into the pad.
    """
    pads = {p.name: p for p in kit.pads}
    if pad not in pads:
        raise ValueError(f"no pad {pad!r} in this kit; pads are {sorted(pads)}")
    centre = np.array(pads[pad].pos)
    active = (0, 1, 3, 5) if kit.dof == 7 else (0, 1, 3)
    q0 = ready_posture(kit.dof)
    hi = tip_ik(centre + [0, 0, above], q0, kit.dof, kit.stick_length, active=active)
    lo = tip_ik(centre - [0, 0, below], hi, kit.dof, kit.stick_length, active=active)
    return hi, lo
