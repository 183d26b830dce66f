"""MJCF builder: a Barrett WAM (4- or 7-DoF) holding a drumstick, and a kit of up to four drum pads.

The arm's data (masses, gains, limits, names) are in :mod:`blend_rl.envs.drumkit.robot`, the kit
(:class:`KitSpec`, :class:`PadSpec`) in :mod:`blend_rl.envs.drumkit.kit`; both are re-exported here.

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
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from blend_rl.envs.drumkit.kinematics import DH_ROWS, JOINT_LIMITS, TOOL_D_4DOF, joint_limits, tip_ik
from blend_rl.envs.drumkit.kit import DEFAULT_PADS, FOUR_PAD_KIT, KitSpec, PadSpec
from blend_rl.envs.drumkit.robot import (
    ARMATURE,
    BASE_MASS,
    FORCE_LIMITS,
    KP,
    KV,
    LINK_MASSES_4DOF,
    LINK_MASSES_7DOF,
    READY_POSTURE_4DOF,
    READY_POSTURE_7DOF,
    STICK_MASS,
    STICK_RADIUS,
    TIMESTEP,
    TIP_MASS,
    TIP_RADIUS,
    actuator_names,
    joint_names,
    link_body_names,
    link_masses,
    ready_posture,
)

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


def _fmt(*xs: float) -> str:
    # Full precision: MuJoCo's site pose must match the numpy DH chain to ~1e-12, not to 6 digits.
    return " ".join(repr(float(x)) for x in xs)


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
