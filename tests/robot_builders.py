"""Small humanoid models in different conventions, written for the importer's tests."""

from __future__ import annotations

from pathlib import Path


def _inertial(mass: float, xyz: str, size: float) -> str:
    i = mass * size * size / 6
    return (f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="{i:.3g}" iyy="{i:.3g}" izz="{i * 0.5:.3g}" ixy="0" ixz="0" '
            'iyz="0"/></inertial>')


def write_camel_urdf(path: Path) -> Path:
    """CamelCase names, a T-pose zero, mirrored right-side axes, no spine, meshes that do
    not resolve (package:// paths), no limits on the arms."""
    links: list[str] = []
    joints: list[str] = []

    def link(name: str, mass: float, com: str, size: float = 0.04) -> None:
        links.append(f'<link name="{name}">{_inertial(mass, com, size)}<collision><geometry>'
                     f'<mesh filename="package://camelbot/meshes/{name}.stl"/></geometry>'
                     "</collision></link>")

    def joint(name: str, parent: str, child: str, xyz: str, axis: str,
              limit: tuple[float, float] | None) -> None:
        lim = (f'<limit lower="{limit[0]}" upper="{limit[1]}" effort="1.5" velocity="5"/>'
               if limit else '<limit effort="1.5" velocity="5"/>')
        kind = "revolute" if limit else "continuous"
        joints.append(f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
                      f'<child link="{child}"/><origin xyz="{xyz}" rpy="0 0 0"/>'
                      f'<axis xyz="{axis}"/>{lim}</joint>')

    link("Pelvis", 1.2, "0 0 0.1", 0.12)
    for side, sy in (("Left", 1), ("Right", -1)):
        m = 1 if sy > 0 else -1   # the right side's axes are mirrored
        link(f"{side}HipYawLink", 0.05, "0 0 -0.01")
        link(f"{side}HipRollLink", 0.05, "0 0 -0.01")
        link(f"{side}Thigh", 0.15, "0 0 -0.09")
        link(f"{side}Shin", 0.12, "0 0 -0.09")
        link(f"{side}AnklePitchLink", 0.05, "0 0 -0.01")
        link(f"{side}Foot", 0.08, "0.02 0 -0.02")
        joint(f"{side}HipYaw", "Pelvis", f"{side}HipYawLink", f"0 {0.05 * sy} 0",
              f"0 0 {m}", (-0.5, 0.5))
        joint(f"{side}HipRoll", f"{side}HipYawLink", f"{side}HipRollLink", "0 0 -0.02",
              f"{m} 0 0", (-0.4, 0.4))
        joint(f"{side}HipPitch", f"{side}HipRollLink", f"{side}Thigh", "0 0 0",
              f"0 {m} 0", (-1.5, 0.5))
        joint(f"{side}Knee", f"{side}Thigh", f"{side}Shin", "0 0 -0.18", f"0 {m} 0",
              (0.0, 2.0) if m > 0 else (-2.0, 0.0))
        joint(f"{side}AnklePitch", f"{side}Shin", f"{side}AnklePitchLink", "0 0 -0.18",
              f"0 {m} 0", (-0.8, 0.8))
        joint(f"{side}AnkleRoll", f"{side}AnklePitchLink", f"{side}Foot", "0 0 0",
              f"{m} 0 0", (-0.4, 0.4))
        # arms out sideways at zero (a T-pose)
        link(f"{side}ShoulderLink", 0.03, f"0 {0.01 * sy} 0")
        link(f"{side}UpperArm", 0.1, f"0 {0.05 * sy} 0")
        link(f"{side}Forearm", 0.08, f"0 {0.05 * sy} 0")
        joint(f"{side}ShoulderPitch", "Pelvis", f"{side}ShoulderLink",
              f"0 {0.1 * sy} 0.22", f"0 {m} 0", None)
        joint(f"{side}ShoulderRoll", f"{side}ShoulderLink", f"{side}UpperArm",
              f"0 {0.02 * sy} 0", f"{m} 0 0", None)
        joint(f"{side}Elbow", f"{side}UpperArm", f"{side}Forearm", f"0 {0.1 * sy} 0",
              f"0 0 {m}", None)
    link("NeckLink", 0.05, "0 0 0.02")
    link("Head", 0.3, "0.01 0 0.05", 0.1)
    joint("NeckYaw", "Pelvis", "NeckLink", "0 0 0.27", "0 0 1", (-1.2, 1.2))
    joint("HeadPitch", "NeckLink", "Head", "0 0 0.03", "0 1 0", (-0.6, 0.6))
    path.write_text('<?xml version="1.0"?>\n<robot name="camelbot">\n' + "\n".join(
        links + joints) + "\n</robot>\n", encoding="utf-8")
    return path


def write_sideways_mjcf(path: Path) -> Path:
    """An MJCF with a waist joint (one spine joint), sideways elbows (axis along x), arms
    hanging at zero, no ranges (limits come from the roles), and names in words."""
    def leg(side: str, y: float) -> str:
        return f"""
      <body name="{side}_thigh" pos="0 {y} -0.02">
        <inertial pos="0 0 -0.09" mass="0.15" diaginertia="4e-4 4e-4 1e-4"/>
        <joint name="{side}_hip_yaw" axis="0 0 1"/>
        <joint name="{side}_hip_roll" axis="1 0 0"/>
        <joint name="{side}_hip_pitch" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.18" size="0.02" contype="0" conaffinity="0"/>
        <body name="{side}_shin" pos="0 0 -0.18">
          <inertial pos="0 0 -0.09" mass="0.12" diaginertia="3e-4 3e-4 1e-4"/>
          <joint name="{side}_knee" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.18" size="0.02" contype="0" conaffinity="0"/>
          <body name="{side}_foot" pos="0 0 -0.18">
            <inertial pos="0.02 0 -0.02" mass="0.08" diaginertia="1e-4 1e-4 1e-4"/>
            <joint name="{side}_ankle_pitch" axis="0 1 0"/>
            <joint name="{side}_ankle_roll" axis="1 0 0"/>
            <geom type="box" pos="0.02 0 -0.025" size="0.06 0.03 0.005"/>
          </body>
        </body>
      </body>"""

    def arm(side: str, y: float) -> str:
        return f"""
        <body name="{side}_upper_arm" pos="0 {y} 0.18">
          <inertial pos="0 0 -0.05" mass="0.1" diaginertia="1e-4 1e-4 2e-5"/>
          <joint name="{side}_shoulder_pitch" axis="0 1 0"/>
          <joint name="{side}_shoulder_roll" axis="1 0 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.015" contype="0" conaffinity="0"/>
          <body name="{side}_forearm" pos="0 0 -0.1">
            <inertial pos="0 0 -0.05" mass="0.08" diaginertia="1e-4 1e-4 2e-5"/>
            <joint name="{side}_elbow" axis="1 0 0"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.1" size="0.015" contype="0" conaffinity="0"/>
          </body>
        </body>"""

    path.write_text(f"""<mujoco model="sideways">
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.1"/>
    <body name="hips" pos="0 0 0.45">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.6" diaginertia="2e-3 2e-3 2e-3"/>
      <geom type="box" size="0.04 0.07 0.03" contype="0" conaffinity="0"/>
      {leg("left", 0.05)}{leg("right", -0.05)}
      <body name="chest" pos="0 0 0.05">
        <inertial pos="0 0 0.1" mass="0.8" diaginertia="3e-3 3e-3 3e-3"/>
        <joint name="waist" axis="0 0 1"/>
        <geom type="box" pos="0 0 0.1" size="0.04 0.08 0.1" contype="0" conaffinity="0"/>
        {arm("left", 0.1)}{arm("right", -0.1)}
        <body name="head" pos="0 0 0.22">
          <inertial pos="0.01 0 0.05" mass="0.3" diaginertia="5e-4 5e-4 5e-4"/>
          <joint name="neck" axis="0 0 1"/>
          <joint name="nod" axis="0 1 0"/>
          <geom type="sphere" pos="0 0 0.05" size="0.05" contype="0" conaffinity="0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
""", encoding="utf-8")
    return path
