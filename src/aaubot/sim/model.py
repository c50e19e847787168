"""The MuJoCo model of the virtual robot, from the generated MJCF, with test variants.

The default model is exactly ``aaubot.robot.model_files.mjcf_text()`` (floating base,
floor, contacts, limits).  Verification needs variants the seed also used (App. A.2:
the Webots model there had no joint limits and a pinned support foot): :class:`ModelVariant`
can weld the pelvis to the world at a given pose, switch the joint limits off and switch
the floor contacts off.  Variants are made by editing the generated XML, never by hand.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from aaubot.errors import ConfigError
from aaubot.robot.description import RobotDescription
from aaubot.robot.joints import JOINT_NAMES
from aaubot.robot.model_files import mjcf_text

CONTROL_TIMESTEP_S = 1e-3
"""MuJoCo timestep = EPOS sample time (seed eq. 7.21-7.23: T_s = 0.001 s)."""


@dataclass(frozen=True)
class ModelVariant:
    """How the simulated model differs from the generated MJCF (default: not at all).

    ``fixed_base_xyz_quat``: weld the pelvis at this pose (x, y, z, qw, qx, qy, qz) instead
    of the free joint.  ``joint_limits``: keep Table 5.3 limits.  ``contacts``: floor
    contacts on.  ``gravity``: gravity on."""

    fixed_base_xyz_quat: tuple[float, ...] | None = None
    joint_limits: bool = True
    contacts: bool = True
    gravity: bool = True
    timestep_s: float = CONTROL_TIMESTEP_S

    def __post_init__(self) -> None:
        if self.fixed_base_xyz_quat is not None and len(self.fixed_base_xyz_quat) != 7:
            raise ConfigError("fixed_base_xyz_quat needs 7 numbers (x, y, z, qw, qx, qy, qz)")
        if not 0 < self.timestep_s <= 0.01:
            raise ConfigError(f"timestep {self.timestep_s} s out of (0, 0.01]")

    @property
    def floating(self) -> bool:
        return self.fixed_base_xyz_quat is None


def variant_xml(variant: ModelVariant = ModelVariant(),
                desc: RobotDescription | None = None) -> str:
    """The MJCF text of a variant."""
    text = mjcf_text(desc) if desc is not None else mjcf_text()
    if variant == ModelVariant():
        return text
    root = ET.fromstring(text)
    opt = root.find("option")
    opt.set("timestep", f"{variant.timestep_s:.12g}")
    if not variant.gravity:
        opt.set("gravity", "0 0 0")
    world = root.find("worldbody")
    pelvis = world.find("body[@name='pelvis']")
    if variant.fixed_base_xyz_quat is not None:
        free = pelvis.find("freejoint")
        pelvis.remove(free)
        x = variant.fixed_base_xyz_quat
        pelvis.set("pos", " ".join(f"{v:.17g}" for v in x[:3]))
        pelvis.set("quat", " ".join(f"{v:.17g}" for v in x[3:]))
    if not variant.joint_limits:
        for j in root.iter("joint"):
            j.set("limited", "false")
            j.attrib.pop("range", None)
    if not variant.contacts:
        for g in root.iter("geom"):
            g.set("contype", "0")
            g.set("conaffinity", "0")
        for d in root.iter("default"):
            for g in d.findall("geom"):
                g.set("contype", "0")
                g.set("conaffinity", "0")
    return ET.tostring(root, encoding="unicode")


def load_model(variant: ModelVariant = ModelVariant(),
               desc: RobotDescription | None = None) -> mujoco.MjModel:
    """Compile the model; a compiler error is reported as :class:`ConfigError`."""
    try:
        model = mujoco.MjModel.from_xml_string(variant_xml(variant, desc))
    except ValueError as exc:  # mujoco reports XML/compile errors as ValueError
        raise ConfigError(f"MuJoCo could not compile the AAU-BOT1 model: {exc}") from exc
    return model


@dataclass(frozen=True)
class ModelIndex:
    """Addresses of the seed joints, bodies, geoms and sensors inside one MjModel."""

    qpos: np.ndarray  # (19,) qpos address of each seed joint
    dof: np.ndarray  # (19,) dof address of each seed joint
    actuator: np.ndarray  # (19,) actuator id, -1 for the passive toes
    joint_body: np.ndarray  # (19,) body whose frame origin is the joint's axis point
    link_body: np.ndarray  # (n_links,) body ids in description link order
    mass_diag: np.ndarray  # (19,) index into MjData.M of each joint's diagonal entry
    foot_geoms: dict[str, tuple[int, ...]]  # 'right'/'left' -> contact geom ids
    floor_geom: int
    sensor_adr: dict[str, tuple[int, int]]  # sensor name -> (adr, dim)
    base_qpos: int | None  # qpos address of the free joint, None if welded

    @classmethod
    def build(cls, model: mujoco.MjModel, desc: RobotDescription) -> ModelIndex:
        jid = [model.joint(n).id for n in JOINT_NAMES]
        qpos = np.array([model.jnt_qposadr[j] for j in jid])
        dof = np.array([model.jnt_dofadr[j] for j in jid])
        act = np.array([model.actuator(n).id if spec.actuated else -1
                        for n, spec in zip(JOINT_NAMES, desc.joints, strict=True)])
        joint_body = np.array([model.jnt_bodyid[j] for j in jid])
        link_body = np.array([model.body(lk.name).id for lk in desc.links])
        diag = model.M_rowadr + model.M_rownnz - 1
        feet = {}
        for side in ("right", "left"):
            feet[side] = (model.geom(f"{side}_foot_sole").id,
                          model.geom(f"{side}_toe_link_toe").id)
        sensors = {model.sensor(i).name: (int(model.sensor_adr[i]), int(model.sensor_dim[i]))
                   for i in range(model.nsensor)}
        base = None
        for j in range(model.njnt):
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                base = int(model.jnt_qposadr[j])
        return cls(qpos, dof, act, joint_body, link_body, diag[dof], feet,
                   model.geom("floor").id, sensors, base)


__all__ = ["CONTROL_TIMESTEP_S", "ModelIndex", "ModelVariant", "load_model", "variant_xml"]
