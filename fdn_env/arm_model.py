"""Parametric MJCF of the 6-DoF hydraulic grinding arm, its wrist F/T sensor, the grinder and the gypsum block.

Frames: base frame = MuJoCo world frame, x forward, z up. The arm moves in the x–z plane: J1 (yaw, z axis), J5 (roll
about the tool axis) and J6 (about x) are held by stiff position servos; J2–J4 are pitch joints about +y driven by
the hydraulic model (``fdn_env.hydraulics``) through ``qfrc_applied``. With ``q2 + q3 + q4 = 0`` the tool points
straight down and the drum axis is parallel to base +y.

The MuJoCo model carries no cutting contacts: every geom has ``contype = conaffinity = 0``. The cutting wrench is
applied to the ``grinder`` body through ``data.xfrc_applied`` (a force in ``qfrc_applied`` would be invisible to the
F/T sensor). The block is a visual box plus a visual height field mirroring the numpy height map.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np

__all__ = [
    "ArmGeometry", "build_mjcf", "build_model", "planar_forward", "planar_inverse", "planar_jacobian",
    "JOINT_NAMES", "HYDRAULIC_JOINTS", "HELD_JOINTS", "default_asset_path", "write_default_asset",
]

JOINT_NAMES = ("J1", "J2", "J3", "J4", "J5", "J6")
#: indices (0-based, J1 = 0) of the joints driven by the hydraulic model
HYDRAULIC_JOINTS = (1, 2, 3)
#: indices of the joints held by stiff position servos
HELD_JOINTS = (0, 4, 5)


@dataclass(frozen=True)
class ArmGeometry:
    """Link lengths [m], masses [kg] and block layout of the arm model.

    Attributes:
        column_height: base plate top -> J2 axis height contribution of the J1 column, m.
        upper_arm: J2 -> J3 distance, m.  forearm: J3 -> J4 distance, m.
        wrist: J4 -> J5, m.  wrist2: J5 -> J6, m.  ft_offset: J6 -> F/T origin, m.
        ft_to_drum: F/T origin -> drum axis along the tool axis, m (drum contact ~ ft_to_drum + radius away).
        drum_radius, drum_width: grinder drum size, m.
        m_*: link masses, kg.
        mount_hz, mount_zeta: elastomer tool mount between the F/T sensor and the grinder (six spring-damper joints
            tuned on the grinder's own mass and inertia): uncoupled natural frequency, Hz, and damping ratio, -
            (vibration-isolating elastomer mounts: 5–20 Hz, ζ 0.05–0.3; ``mount_hz = 0`` makes the mount rigid).
        mount_rot_hz: uncoupled natural frequency of the mount's three rocking hinges, Hz (0: rigid in rotation).
        mount_travel, mount_tilt: travel of the mount's snubbers (the stops of an isolator's rated deflection) in
            translation, m, and rotation, rad; the stops are MuJoCo joint limits with a damped constraint of time
            constant ``mount_stop_s`` (critically damped); 0 = no stop.
        block_*: gypsum block box (centre x, half sizes, top height), m.
    """

    base_height: float = 0.20
    column_height: float = 0.30
    upper_arm: float = 0.70
    forearm: float = 0.60
    wrist: float = 0.15
    wrist2: float = 0.10
    ft_offset: float = 0.05
    ft_to_drum: float = 0.23
    drum_radius: float = 0.075
    drum_width: float = 0.040
    m_column: float = 20.0
    m_upper_arm: float = 30.0
    m_forearm: float = 18.0
    m_wrist: float = 6.0
    m_wrist2: float = 3.0
    m_ft: float = 0.6
    m_grinder: float = 11.0
    mount_hz: float = 10.0
    mount_zeta: float = 0.15
    mount_rot_hz: float = 10.0
    mount_travel: float = 0.0
    mount_tilt: float = 0.0
    mount_stop_s: float = 0.005
    block_x0: float = 0.60
    block_x1: float = 1.10
    block_half_y: float = 0.10
    block_top: float = 0.12
    hfield_nrow: int = 2
    hfield_ncol: int = 250

    @property
    def shoulder_height(self) -> float:
        """Height of the J2 axis above the base, m."""
        return self.base_height + self.column_height

    @property
    def tool_length(self) -> float:
        """J4 axis -> drum axis along the tool, m."""
        return self.wrist + self.wrist2 + self.ft_offset + self.ft_to_drum

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        return asdict(self)


def _check_mount(g: ArmGeometry) -> None:
    for name in ("mount_travel", "mount_tilt"):
        if not getattr(g, name) >= 0.0:
            raise ValueError(f"ArmGeometry.{name} must be >= 0 (0 = no stop), got {getattr(g, name)!r}")
    if (g.mount_travel > 0.0 or g.mount_tilt > 0.0) and not g.mount_stop_s > 0.0:
        raise ValueError(f"ArmGeometry.mount_stop_s must be > 0 s, got {g.mount_stop_s!r}")


def _mount_joints(g: ArmGeometry, tool_drop: float) -> str:
    """MJCF joints of the elastomer tool mount: three slides and three hinges at the grinder's flange with stiffness
    ``m ω²`` (``I ω²`` about the flange) and damping ``2 ζ √(k m)``, ω = 2π ``mount_hz``; empty when rigid."""
    _check_mount(g)
    if g.mount_hz <= 0.0:
        return ""
    w = 2.0 * math.pi * g.mount_hz
    m = g.m_grinder
    d = 0.55 * tool_drop  # flange -> grinder centre of mass, m
    ixx, iyy, izz = (float(v) for v in _box_inertia(m, 0.12, 0.14, tool_drop).split())
    rows = []
    wr = 2.0 * math.pi * g.mount_rot_hz
    joints = [("mount_x", "slide", "1 0 0", m, w), ("mount_y", "slide", "0 1 0", m, w),
              ("mount_z", "slide", "0 0 1", m, w)]
    if g.mount_rot_hz > 0.0:  # rocking hinges at the flange (inertia about the flange)
        joints += [("mount_rx", "hinge", "1 0 0", ixx + m * d * d, wr),
                   ("mount_ry", "hinge", "0 1 0", iyy + m * d * d, wr), ("mount_rz", "hinge", "0 0 1", izz, wr)]
    for name, kind, axis, inertia, omega in joints:
        k = inertia * omega * omega
        c = 2.0 * g.mount_zeta * math.sqrt(k * inertia)
        stop = g.mount_travel if kind == "slide" else g.mount_tilt
        limit = (f' limited="true" range="{-stop:.6g} {stop:.6g}" solreflimit="{g.mount_stop_s:.6g} 1"'
                 if stop > 0.0 else "")
        rows.append(f'<joint name="{name}" type="{kind}" axis="{axis}" stiffness="{k:.6g}" damping="{c:.6g}"'
                    f'{limit}/>')
    pad = "\n" + " " * 22
    return pad + pad.join(rows)


def _box_inertia(mass: float, lx: float, ly: float, lz: float) -> str:
    ixx = mass * (ly**2 + lz**2) / 12.0
    iyy = mass * (lx**2 + lz**2) / 12.0
    izz = mass * (lx**2 + ly**2) / 12.0
    return f"{ixx:.6g} {iyy:.6g} {izz:.6g}"


def build_mjcf(geom: ArmGeometry | None = None) -> str:
    """The MJCF XML text of the arm + grinder + block for ``geom`` (defaults: :class:`ArmGeometry`)."""
    g = geom or ArmGeometry()
    L2, L3 = g.upper_arm, g.forearm
    tool_drop = g.ft_to_drum
    block_cx = 0.5 * (g.block_x0 + g.block_x1)
    block_hx = 0.5 * (g.block_x1 - g.block_x0)
    hf_hz = 0.03  # elevation range of the visual height field, m (covers the cut depth)
    return f"""
<mujoco model="hydra_grinder">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.85 0.70 0.15 1"/>
    <joint damping="0" armature="0"/>
    <position ctrllimited="false" forcelimited="false"/>
  </default>
  <asset>
    <hfield name="block_surface" nrow="{g.hfield_nrow}" ncol="{g.hfield_ncol}"
            size="{block_hx:.6g} {g.block_half_y * 0.5:.6g} {hf_hz:.6g} 0.001"/>
    <texture name="grid" type="2d" builtin="checker" rgb1=".25 .25 .28" rgb2=".3 .3 .33" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0.6 -1.5 2.5" dir="0 0.6 -1" directional="true"/>
    <camera name="side" pos="0.9 -2.2 0.7" xyaxes="1 0 0 0 0.3 1"/>
    <geom name="floor" type="plane" size="3 3 0.1" material="floor"/>
    <body name="base">
      <geom type="cylinder" size="0.14 {0.5 * g.base_height:.6g}" pos="0 0 {0.5 * g.base_height:.6g}"
            rgba=".5 .5 .5 1"/>
      <body name="link1" pos="0 0 {g.base_height:.6g}">
        <joint name="J1" type="hinge" axis="0 0 1" range="-3.0 3.0"/>
        <inertial pos="0 0 {0.5 * g.column_height:.6g}" mass="{g.m_column:.6g}"
                  diaginertia="{_box_inertia(g.m_column, 0.18, 0.18, g.column_height)}"/>
        <geom type="cylinder" size="0.09 {0.5 * g.column_height:.6g}" pos="0 0 {0.5 * g.column_height:.6g}"
              rgba=".5 .5 .5 1"/>
        <body name="link2" pos="0 0 {g.column_height:.6g}">
          <joint name="J2" type="hinge" axis="0 1 0" range="-1.6 1.2"/>
          <inertial pos="{0.45 * L2:.6g} 0 0" mass="{g.m_upper_arm:.6g}"
                    diaginertia="{_box_inertia(g.m_upper_arm, L2, 0.12, 0.12)}"/>
          <geom type="capsule" fromto="0 0 0 {L2:.6g} 0 0" size="0.06"/>
          <body name="link3" pos="{L2:.6g} 0 0">
            <joint name="J3" type="hinge" axis="0 1 0" range="-0.5 2.9"/>
            <inertial pos="{0.45 * L3:.6g} 0 0" mass="{g.m_forearm:.6g}"
                      diaginertia="{_box_inertia(g.m_forearm, L3, 0.1, 0.1)}"/>
            <geom type="capsule" fromto="0 0 0 {L3:.6g} 0 0" size="0.05"/>
            <body name="link4" pos="{L3:.6g} 0 0">
              <joint name="J4" type="hinge" axis="0 1 0" range="-2.1 2.1"/>
              <inertial pos="0 0 {-0.5 * g.wrist:.6g}" mass="{g.m_wrist:.6g}"
                        diaginertia="{_box_inertia(g.m_wrist, 0.1, 0.1, g.wrist)}"/>
              <geom type="capsule" fromto="0 0 0 0 0 {-g.wrist:.6g}" size="0.045"/>
              <body name="link5" pos="0 0 {-g.wrist:.6g}">
                <joint name="J5" type="hinge" axis="0 0 1" range="-3.0 3.0"/>
                <inertial pos="0 0 {-0.5 * g.wrist2:.6g}" mass="{g.m_wrist2:.6g}"
                          diaginertia="{_box_inertia(g.m_wrist2, 0.08, 0.08, g.wrist2)}"/>
                <geom type="cylinder" size="0.045 {0.5 * g.wrist2:.6g}" pos="0 0 {-0.5 * g.wrist2:.6g}"/>
                <body name="link6" pos="0 0 {-g.wrist2:.6g}">
                  <joint name="J6" type="hinge" axis="1 0 0" range="-2.0 2.0"/>
                  <inertial pos="0 0 -0.01" mass="0.8" diaginertia="0.002 0.002 0.002"/>
                  <body name="ft_body" pos="0 0 {-g.ft_offset:.6g}">
                    <inertial pos="0 0 -0.01" mass="{g.m_ft:.6g}" diaginertia="0.001 0.001 0.001"/>
                    <geom type="cylinder" size="0.05 0.012" pos="0 0 -0.012" rgba=".2 .2 .2 1"/>
                    <site name="ft" pos="0 0 0" size="0.01"/>
                    <body name="grinder" pos="0 0 -0.024">{_mount_joints(g, tool_drop)}
                      <inertial pos="0 0 {-0.55 * tool_drop:.6g}" mass="{g.m_grinder:.6g}"
                                diaginertia="{_box_inertia(g.m_grinder, 0.12, 0.14, tool_drop)}"/>
                      <geom type="box" size="0.05 0.035 {0.5 * (tool_drop - 0.03):.6g}"
                            pos="0 -0.05 {-0.5 * (tool_drop - 0.03):.6g}" rgba=".35 .35 .4 1"/>
                      <geom name="drum" type="cylinder" size="{g.drum_radius:.6g} {0.5 * g.drum_width:.6g}"
                            pos="0 0 {-(tool_drop - 0.024):.6g}" zaxis="0 1 0" rgba=".7 .7 .75 1"/>
                      <site name="drum_center" pos="0 0 {-(tool_drop - 0.024):.6g}" size="0.005"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="block" pos="{block_cx:.6g} 0 0">
      <geom name="block_body" type="box" size="{block_hx:.6g} {g.block_half_y:.6g} {0.5 * (g.block_top - hf_hz):.6g}"
            pos="0 0 {0.5 * (g.block_top - hf_hz):.6g}" rgba=".92 .9 .85 1"/>
      <geom name="block_surface" type="hfield" hfield="block_surface" pos="0 0 {g.block_top - hf_hz:.6g}"
            rgba=".92 .9 .85 1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="hold_J1" joint="J1" kp="2e5" kv="4e3"/>
    <position name="hold_J5" joint="J5" kp="2e4" kv="150"/>
    <position name="hold_J6" joint="J6" kp="2e4" kv="150"/>
  </actuator>
  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
  </sensor>
</mujoco>
"""


def build_model(geom: ArmGeometry | None = None) -> mujoco.MjModel:
    """Compile the MJCF of :func:`build_mjcf` into an ``MjModel`` (timestep 1 ms, implicitfast)."""
    return mujoco.MjModel.from_xml_string(build_mjcf(geom))


def planar_forward(geom: ArmGeometry, q2: float, q3: float, q4: float) -> tuple[float, float, float]:
    """Drum-centre (x, z) [m] and tool pitch ``q2 + q3 + q4`` [rad] in the base x–z plane (J1 = J5 = J6 = 0)."""
    c2, s2 = math.cos(q2), math.sin(q2)
    c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
    th = q2 + q3 + q4
    tl = geom.tool_length
    x = geom.upper_arm * c2 + geom.forearm * c23 - tl * math.sin(th)
    z = geom.shoulder_height - geom.upper_arm * s2 - geom.forearm * s23 - tl * math.cos(th)
    return x, z, th


def planar_jacobian(geom: ArmGeometry, q2: float, q3: float, q4: float):
    """(3, 3) Jacobian of (x, z, pitch) of the drum centre with respect to (q2, q3, q4)."""
    L2, L3, tl = geom.upper_arm, geom.forearm, geom.tool_length
    s2, c2 = math.sin(q2), math.cos(q2)
    s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
    th = q2 + q3 + q4
    st, ct = math.sin(th), math.cos(th)
    return np.array(
        [
            [-L2 * s2 - L3 * s23 - tl * ct, -L3 * s23 - tl * ct, -tl * ct],
            [-L2 * c2 - L3 * c23 + tl * st, -L3 * c23 + tl * st, tl * st],
            [1.0, 1.0, 1.0],
        ]
    )


def planar_inverse(geom: ArmGeometry, x: float, z: float, pitch: float = 0.0) -> tuple[float, float, float]:
    """Elbow-up (q2, q3, q4) [rad] placing the drum centre at (x, z) [m] with tool pitch ``pitch`` [rad].

    Raises:
        ValueError: if the point is out of reach.
    """
    tl = geom.tool_length
    wx = x + tl * math.sin(pitch)
    wz = z + tl * math.cos(pitch) - geom.shoulder_height
    L2, L3 = geom.upper_arm, geom.forearm
    d2 = wx * wx + wz * wz
    c = (d2 - L2 * L2 - L3 * L3) / (2.0 * L2 * L3)
    if not -1.0 <= c <= 1.0:
        raise ValueError(f"planar_inverse: drum centre ({x:.3f}, {z:.3f}) m is out of reach")
    phi3 = -math.acos(c)
    phi2 = math.atan2(wz, wx) - math.atan2(L3 * math.sin(phi3), L2 + L3 * math.cos(phi3))
    q2, q3 = -phi2, -phi3
    return q2, q3, pitch - q2 - q3


#: the shipped MJCF of the default geometry (kept equal to ``build_mjcf()`` by a test)
DEFAULT_ASSET = "hydra_grinder.xml"
_ASSET_HEADER = (
    "<!-- Generated by fdn_env.arm_model.build_mjcf() with the default ArmGeometry; regenerate with\n"
    '     python -c "from fdn_env.arm_model import write_default_asset; write_default_asset()" -->'
)


def default_asset_path() -> Path:
    """Path of the shipped default MJCF file ``fdn_env/assets/hydra_grinder.xml``."""
    return Path(__file__).resolve().parent / "assets" / DEFAULT_ASSET


def write_default_asset() -> None:
    """(Re)write ``fdn_env/assets/hydra_grinder.xml`` from :func:`build_mjcf` with the default geometry."""
    default_asset_path().write_text(_ASSET_HEADER + build_mjcf())
