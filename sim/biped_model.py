"""The paper's 5-link planar biped (Table II, Fig. 4): parameters, model, URDF.

Conventions, the one place they are defined (the rest of the project follows them):

* The sagittal plane is pinocchio's x-z plane: x forward, z up. Every joint turns
  about the axis (0, -1, 0), i.e. out of the page, so a positive angle turns +x
  towards +z (counter-clockwise in the x-z picture).
* The model is fixed-base: the universe frame is the *stance foot*; the joints are
  chained as in the paper's Denavit-Hartenberg figure:

  ====  ==============  ==================================================
  q1    stance ankle    absolute angle of the stance shank (foot -> knee)
  q2    stance knee     stance thigh relative to stance shank
  q3    swing hip       swing thigh (hip -> knee) relative to stance thigh
  q4    swing knee      swing shank (knee -> foot) relative to swing thigh
  q5    trunk           trunk (hip -> trunk tip) relative to stance thigh
  ====  ==============  ==================================================

* Zero configuration ``q = 0``: every segment lies along +x (the robot flat on the
  ground, pointing forward). Upright standing is ``STANDING = (pi/2, 0, pi, 0, 0)``.
  Trunk orientation is ``theta_T = q1 + q2 + q5`` (pi/2 = upright).
* Knees bend forward like a human's: ``q2 > 0`` on the stance leg, ``q4 < 0`` on the
  swing leg; ``q2 = 0`` / ``q4 = 0`` is the straight-leg singularity.
* Segment CoMs sit at the middle of each segment (Table II); feet are massless points.

The module builds the fixed-base pinocchio model (`build_model`, or the equivalent
URDF from `to_urdf` / `load_urdf_model`) and converts joint angles to and from
absolute segment angles. The robot's kinematics and dynamics are `wbc.sim.biped.Biped`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from wbc import checks
from wbc.exceptions import InvalidParameterError

#: joint names in q order (q1..q5)
JOINTS = ("stance_ankle", "stance_knee", "swing_hip", "swing_knee", "trunk")
#: operational frames added to the model
FRAMES = ("stance_foot", "stance_knee_frame", "hip", "swing_knee_frame", "swing_foot", "trunk_tip")
#: rotation axis of every joint (out of the x-z page)
AXIS = np.array([0.0, -1.0, 0.0])
#: indices of x and z in 3-D vectors (the sagittal plane)
PLANE = (0, 2)
#: upright standing configuration [rad]
STANDING = np.array([np.pi / 2, 0.0, np.pi, 0.0, 0.0])
NQ = 5


@dataclass(frozen=True)
class BipedParams:
    """Segment parameters of the 5-link biped, Table II defaults.

    Inertias are about each segment's own CoM [kg m^2]; CoMs are at ``com_ratio`` of
    each segment's length from its proximal joint (0.5 = middle, as in the paper).
    Both legs share the shank and thigh parameters (the legs must be equal so that
    relabelling the legs at a step maps the model onto itself).
    """

    shank_mass: float = 5.0
    thigh_mass: float = 5.0
    trunk_mass: float = 60.0
    shank_inertia: float = 0.01
    thigh_inertia: float = 0.01
    trunk_inertia: float = 1.0
    shank_length: float = 0.48
    thigh_length: float = 0.48
    trunk_length: float = 0.48
    com_ratio: float = 0.5
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for name in ("shank_mass", "thigh_mass", "trunk_mass"):
            checks.positive(name, getattr(self, name), "[kg]")
        for name in ("shank_inertia", "thigh_inertia", "trunk_inertia"):
            checks.positive(name, getattr(self, name), "[kg m^2]")
        for name in ("shank_length", "thigh_length", "trunk_length"):
            checks.positive(name, getattr(self, name), "[m]")
        checks.in_range("com_ratio", self.com_ratio, 0.0, 1.0, closed=True)
        checks.positive("gravity", self.gravity, "[m/s^2]")

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot [kg]."""
        return 2 * (self.shank_mass + self.thigh_mass) + self.trunk_mass

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def _segment_inertia(mass: float, length: float, inertia: float, ratio: float) -> pin.Inertia:
    # Only I_yy acts in the plane; the other two axes get the same value so the
    # 3-D inertia stays physically valid.
    return pin.Inertia(mass, np.array([ratio * length, 0.0, 0.0]), inertia * np.eye(3))


def build_model(params: BipedParams | None = None) -> pin.Model:
    """Build the fixed-base pinocchio model of the biped (joint order q1..q5).

    Args:
        params: segment parameters; Table II by default.

    Returns:
        A pinocchio Model with joints `JOINTS`, frames `FRAMES` and gravity (0, 0, -g).
    """
    p = params or BipedParams()
    model = pin.Model()
    model.name = "biped5"
    model.gravity = pin.Motion(np.array([0.0, 0.0, -p.gravity]), np.zeros(3))
    joint = pin.JointModelRevoluteUnaligned(AXIS)

    def along_x(length: float) -> pin.SE3:
        return pin.SE3(np.eye(3), np.array([length, 0.0, 0.0]))

    def add(parent: int, offset: float, name: str, mass: float, length: float, inertia: float):
        jid = model.addJoint(parent, joint, along_x(offset), name)
        model.appendBodyToJoint(
            jid, _segment_inertia(mass, length, inertia, p.com_ratio), pin.SE3.Identity()
        )
        return jid

    ankle = add(0, 0.0, JOINTS[0], p.shank_mass, p.shank_length, p.shank_inertia)
    knee = add(ankle, p.shank_length, JOINTS[1], p.thigh_mass, p.thigh_length, p.thigh_inertia)
    hip_s = add(knee, p.thigh_length, JOINTS[2], p.thigh_mass, p.thigh_length, p.thigh_inertia)
    knee_s = add(hip_s, p.thigh_length, JOINTS[3], p.shank_mass, p.shank_length, p.shank_inertia)
    trunk = add(knee, p.thigh_length, JOINTS[4], p.trunk_mass, p.trunk_length, p.trunk_inertia)

    op = pin.FrameType.OP_FRAME
    for name, jid, offset in (
        ("stance_foot", 0, 0.0),
        ("stance_knee_frame", knee, 0.0),
        ("hip", trunk, 0.0),
        ("swing_knee_frame", knee_s, 0.0),
        ("swing_foot", knee_s, p.shank_length),
        ("trunk_tip", trunk, p.trunk_length),
    ):
        model.addFrame(pin.Frame(name, jid, along_x(offset), op))
    return model


def segment_angles(q: np.ndarray) -> np.ndarray:
    """Absolute segment angles from joint angles.

    Args:
        q: joint angles (q1..q5) [rad].

    Returns:
        (stance shank, stance thigh, swing thigh, swing shank, trunk) [rad], each from
        +x, counter-clockwise, pointing away from the stance foot along the chain.
    """
    q = checks.array("q", q, (NQ,))
    q1, q2, q3, q4, q5 = q
    return np.array([q1, q1 + q2, q1 + q2 + q3, q1 + q2 + q3 + q4, q1 + q2 + q5])


def from_segment_angles(phi: np.ndarray) -> np.ndarray:
    """Joint angles from absolute segment angles (inverse of `segment_angles`)."""
    phi = checks.array("phi", phi, (NQ,))
    a, b, c, d, e = phi
    return np.array([a, b - a, c - b, d - c, e - b])


def trunk_angle(q: np.ndarray) -> float:
    """Trunk orientation theta_T = q1 + q2 + q5 [rad] (pi/2 = upright)."""
    return float(q[0] + q[1] + q[4])


# --------------------------------------------------------------------------- URDF

#: URDF link of each moving segment, in joint order (the joint's child link)
LINKS = ("stance_shank", "stance_thigh", "swing_thigh", "swing_shank", "trunk_link")
#: default location of the shipped URDF (generated by `write_urdf`)
URDF_PATH = "data/biped5.urdf"


def to_urdf(params: BipedParams | None = None) -> str:
    """URDF text of the same robot as `build_model` (same joints, frames and inertias).

    Joints turn about ``0 -1 0``; the limits are +-2 pi only because URDF requires
    them (``continuous`` would make pinocchio use a (cos, sin) pair per joint). The
    massless points of `FRAMES` are massless links on fixed joints, which pinocchio
    turns into frames of the same names. Gravity is not part of URDF: pinocchio's
    default (0, 0, -9.81) equals Table II's.

    Args:
        params: segment parameters; Table II by default.

    Returns:
        The URDF document as a string (floats written with `repr`, so exact).
    """
    p = params or BipedParams()
    if not isinstance(p, BipedParams):
        raise InvalidParameterError(f"params must be a BipedParams, got {type(p).__name__}")
    shank = (p.shank_mass, p.shank_inertia, p.shank_length)
    thigh = (p.thigh_mass, p.thigh_inertia, p.thigh_length)
    trunk = (p.trunk_mass, p.trunk_inertia, p.trunk_length)
    seg = dict(zip(LINKS, (shank, thigh, thigh, shank, trunk), strict=True))
    # (joint, parent link, child link, offset along the parent's x [m])
    joints = (
        ("stance_ankle", "stance_foot", "stance_shank", 0.0),
        ("stance_knee", "stance_shank", "stance_thigh", p.shank_length),
        ("swing_hip", "stance_thigh", "swing_thigh", p.thigh_length),
        ("swing_knee", "swing_thigh", "swing_shank", p.thigh_length),
        ("trunk", "stance_thigh", "trunk_link", p.thigh_length),
    )
    fixed = (  # massless frames, as in build_model
        ("stance_knee_frame", "stance_thigh", 0.0),
        ("hip", "trunk_link", 0.0),
        ("swing_knee_frame", "swing_shank", 0.0),
        ("swing_foot", "swing_shank", p.shank_length),
        ("trunk_tip", "trunk_link", p.trunk_length),
    )
    out = ['<?xml version="1.0"?>', "<!-- generated by wbc.sim.biped.to_urdf; do not edit -->"]
    out.append('<robot name="biped5">')
    out.append('  <link name="stance_foot"/>')
    for name, (mass, inertia, length) in seg.items():
        i = repr(inertia)
        out += [
            f'  <link name="{name}">',
            "    <inertial>",
            f'      <origin xyz="{p.com_ratio * length!r} 0 0" rpy="0 0 0"/>',
            f'      <mass value="{mass!r}"/>',
            f'      <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>',
            "    </inertial>",
            "  </link>",
        ]
    lim = repr(2 * math.pi)
    for name, parent, child, offset in joints:
        out += [
            f'  <joint name="{name}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <origin xyz="{offset!r} 0 0" rpy="0 0 0"/>',
            '    <axis xyz="0 -1 0"/>',
            f'    <limit lower="-{lim}" upper="{lim}" effort="1000.0" velocity="100.0"/>',
            "  </joint>",
        ]
    for name, parent, offset in fixed:
        out += [
            f'  <link name="{name}"/>',
            f'  <joint name="{name}_fixed" type="fixed">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{name}"/>',
            f'    <origin xyz="{offset!r} 0 0" rpy="0 0 0"/>',
            "  </joint>",
        ]
    out.append("</robot>")
    return "\n".join(out) + "\n"


def _shipped_urdf() -> Path:
    return Path(str(resources.files("wbc.sim").joinpath(URDF_PATH)))


def write_urdf(path: str | Path | None = None, params: BipedParams | None = None) -> Path:
    """Write `to_urdf(params)` to `path` (default: the shipped ``sim/data/biped5.urdf``)."""
    target = Path(path) if path is not None else _shipped_urdf()
    target.write_text(to_urdf(params))
    return target


def load_urdf_model(path: str | Path | None = None) -> pin.Model:
    """Load a biped URDF (default: the shipped one) as a fixed-base pinocchio model.

    Args:
        path: URDF file; None loads ``wbc/sim/data/biped5.urdf``.

    Returns:
        The pinocchio Model; its joint order is q1..q5 and its frames include `FRAMES`.
    """
    file = _shipped_urdf() if path is None else Path(path)
    if not file.is_file():
        raise InvalidParameterError(f"URDF file {str(file)!r} does not exist")
    model = pin.buildModelFromXML(file.read_text())
    model.name = "biped5"
    return model
