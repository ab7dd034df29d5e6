<!--
  aer_small20: a smaller 20-DOF Dynamixel humanoid, OP3-like (ROBOTIS OP3: 51 cm, 3.1 kg,
  20 x XM430-W350), free base, on a floor. Written for this project (thesis 7.5 / 7.7 on
  MuJoCo). No spine and no collars: one rigid trunk (body "pelvis", which carries the free
  joint) holds the neck, both arms and both legs.

  The joints are exactly those of configs/robots/aer_small20.toml, same names and order (the
  depth-first order of the body tree); names are shared with aer_humanoid so scenes retarget.
  Joint LIMITS ARE NOT HERE: the TOML is their one source of truth, applied by
  sim.models.load_robot_model. A joint given a range here is rejected.

  Conventions as in aer_humanoid.xml: every body frame aligned with the world at the zero pose
  (x forward, y left, z up); *_pitch about y, *_roll about x, *_yaw about z; right-hand rule,
  no mirroring. Zero pose: upright, legs straight, arms hanging at the sides.

  Heights at the zero pose (world z, m): sole 0, ankle 0.030, knee 0.140, hip 0.250, trunk
  origin 0.285, shoulder 0.405, neck 0.435, top of head 0.535.

  Masses: frame/shell geoms (estimated, docs/robots.md) + one visual-only XM430-W350 box
  (82 g) per servo, on the body that carries it (first joint of a body: servo on the parent;
  further joints of a multi-joint body: servo in that body). Total ~3.0 kg.
  The servo classes below are those of aer_humanoid.xml (only XM430-W350 is used here).
-->
<mujoco model="aer_small20">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <visual>
    <global offwidth="1280" offheight="960" azimuth="150" elevation="-15"/>
    <quality shadowsize="4096"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <map znear="0.01"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.1 0.12 0.15"
             width="256" height="256"/>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.32 0.34 0.36"
             rgb2="0.42 0.44 0.46" width="256" height="256" mark="edge" markrgb="0.5 0.5 0.5"/>
    <material name="floor" texture="checker" texrepeat="8 8" reflectance="0.05"/>
    <material name="shell" rgba="0.88 0.88 0.9 1" specular="0.3" shininess="0.4"/>
    <material name="accent" rgba="0.25 0.45 0.8 1" specular="0.3"/>
    <material name="servo" rgba="0.12 0.12 0.13 1" specular="0.5"/>
    <material name="sole" rgba="0.2 0.2 0.22 1"/>
    <material name="eye" rgba="0.1 0.6 0.9 1" emission="0.5"/>
  </asset>

  <!--
    Servo classes: one per Dynamixel model; each sets the joint dynamics, the motor's torque
    range and the visual servo box (case size and mass from the ROBOTIS e-Manual).

    We model the servos in position / PWM (voltage) mode, so the joint damping must contain
    the motor's back-EMF: with the H-bridge applying a voltage, torque = (kt/R) V - (kt ke/R) w,
    and kt ke/R = stall torque / no-load speed (both at the same voltage, so the ratio does
    not depend on the voltage). damping = ToddlerBot's identified viscous damping (measured
    in current mode, where back-EMF is compensated, i.e. the mechanical part) + that back-EMF
    term. Cross-check: MuJoCo Menagerie's system-identified robotis_op3 (XM430-W350 in
    position mode) has damping 1.084, the same order as our 0.864.
    armature (reflected rotor inertia) and frictionloss (gear Coulomb friction) are mechanical
    and do not depend on the mode: ToddlerBot's identified values. (Menagerie OP3 lumps
    armature 0.045 / frictionloss 0.03 for XM430; we keep one source for all three servos.)
    actuatorfrcrange / motor ctrlrange = stall torque, so the summed actuator torque is
    clamped as the real servo saturates.

    XM430-W350: stall 4.1 N.m and 46 rpm at 12 V, 82 g, case 28.5 x 46.5 x 34 mm
      (reference/dynamixel.md, ROBOTIS e-Manual x/xm430-w350).
      back-EMF 4.1 / (46 rpm = 4.817 rad/s) = 0.851; + ToddlerBot XM430-W350 damping 0.0133
      = 0.864. armature 0.0025, frictionloss 0.105 (ToddlerBot XM430-W350).
    XL430-W250: stall 1.5 N.m and 61 rpm at 12 V, 57.2 g, case 28.5 x 46.5 x 34 mm
      (reference/dynamixel.md, e-Manual x/xl430-w250).
      back-EMF 1.5 / (61 rpm = 6.388 rad/s) = 0.235; + 0.0013 = 0.236. armature 0.0083,
      frictionloss 0.069: ToddlerBot's 2XL430 class (the dual-axis XL430: same motor and gear
      train per axis).
    XL330-M288: stall 0.52 N.m and 103 rpm at 5.0 V (its recommended supply; it is a 3.7-6 V
      servo), 18 g, case 20 x 34 x 26 mm: ROBOTIS e-Manual, docs/en/dxl/x/xl330-m288
      (not in reference/dynamixel.md).
      back-EMF 0.52 / (103 rpm = 10.79 rad/s) = 0.048; + 0.001 = 0.049. armature 0.0048,
      frictionloss 0.006: ToddlerBot's XC330 class (same case and gear ratio 288:1 as the
      XL330-M288; closest identified servo).
  -->
  <default>
    <geom contype="1" conaffinity="1" condim="3" friction="1.0 0.005 0.0001" material="shell"
          group="0"/>
    <site group="4" size="0.006" rgba="1 0.2 0.2 1"/>
    <default class="XM430-W350">
      <joint damping="0.864" armature="0.0025" frictionloss="0.105" actuatorfrcrange="-4.1 4.1"/>
      <motor gear="1" ctrlrange="-4.1 4.1"/>
      <geom type="box" size="0.01425 0.017 0.02325" mass="0.082" contype="0" conaffinity="0"
            group="2" material="servo"/>
    </default>
    <default class="XL430-W250">
      <joint damping="0.236" armature="0.0083" frictionloss="0.069" actuatorfrcrange="-1.5 1.5"/>
      <motor gear="1" ctrlrange="-1.5 1.5"/>
      <geom type="box" size="0.01425 0.017 0.02325" mass="0.0572" contype="0" conaffinity="0"
            group="2" material="servo"/>
    </default>
    <default class="XL330-M288">
      <joint damping="0.049" armature="0.0048" frictionloss="0.006" actuatorfrcrange="-0.52 0.52"/>
      <motor gear="1" ctrlrange="-0.52 0.52"/>
      <geom type="box" size="0.01 0.013 0.017" mass="0.018" contype="0" conaffinity="0"
            group="2" material="servo"/>
    </default>
    <default class="sole">
      <geom type="box" material="sole"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" friction="1.0 0.005 0.0001"/>
    <light name="key" type="directional" pos="1.5 -1.0 3" dir="-0.45 0.3 -1" castshadow="true"
           diffuse="0.6 0.6 0.6" specular="0.2 0.2 0.2"/>
    <light name="fill" type="directional" pos="-1.5 1.5 2" dir="0.5 -0.5 -1" castshadow="false"
           diffuse="0.25 0.25 0.25"/>

    <body name="pelvis" pos="0 0 0.285">
      <freejoint name="root"/>
      <camera name="front" mode="trackcom" pos="1.5 0 0.0" xyaxes="0 1 0 0 0 1"/>
      <camera name="side" mode="trackcom" pos="0 1.5 0.0" xyaxes="-1 0 0 0 0 1"/>
      <!-- trunk: frame 0.30 + on-board PC 0.30 + 3S LiPo battery 0.20 + power/IMU board 0.05 -->
      <geom name="trunk" type="box" pos="0 0 0.06" size="0.05 0.07 0.085" mass="0.85"/>
      <site name="torso" pos="0 0 0.08"/>
      <geom name="srv_neck_yaw" class="XM430-W350" pos="0 0 0.125"/>
      <geom name="srv_l_shoulder_pitch" class="XM430-W350" pos="0 0.06 0.12" size="0.01425 0.02325 0.017"/>
      <geom name="srv_r_shoulder_pitch" class="XM430-W350" pos="0 -0.06 0.12" size="0.01425 0.02325 0.017"/>
      <geom name="srv_l_hip_yaw" class="XM430-W350" pos="0 0.035 -0.005"/>
      <geom name="srv_r_hip_yaw" class="XM430-W350" pos="0 -0.035 -0.005"/>

      <body name="neck" pos="0 0 0.15">
        <joint name="neck_yaw" class="XM430-W350" axis="0 0 1"/>
        <!-- frame 0.01 kg -->
        <geom name="neck" type="capsule" fromto="0 0 0.003 0 0 0.022" size="0.015" mass="0.01"/>
        <geom name="srv_head_pitch" class="XM430-W350" pos="0 0 0.018" size="0.01425 0.02325 0.017"/>

        <body name="head" pos="0 0 0.03">
          <joint name="head_pitch" class="XM430-W350" axis="0 1 0"/>
          <!-- shell + camera 0.08 kg -->
          <geom name="head" type="box" pos="0.005 0 0.035" size="0.04 0.045 0.035" mass="0.08"/>
          <geom name="l_eye" type="box" pos="0.045 0.018 0.04" size="0.002 0.007 0.005"
                contype="0" conaffinity="0" group="1" material="eye" mass="0"/>
          <geom name="r_eye" type="box" pos="0.045 -0.018 0.04" size="0.002 0.007 0.005"
                contype="0" conaffinity="0" group="1" material="eye" mass="0"/>
          <site name="head_gaze" pos="0.045 0 0.04"/>
        </body>
      </body>

      <body name="l_upper_arm" pos="0 0.1 0.12">
        <joint name="l_shoulder_pitch" class="XM430-W350" axis="0 1 0"/>
        <joint name="l_shoulder_roll" class="XM430-W350" axis="1 0 0"/>
        <site name="l_shoulder"/>
        <!-- frame 0.03 kg -->
        <geom name="l_upper_arm" type="capsule" fromto="0 0 -0.015 0 0 -0.085" size="0.02"
              mass="0.03"/>
        <geom name="srv_l_shoulder_roll" class="XM430-W350" pos="0 0 -0.012"/>
        <geom name="srv_l_elbow_pitch" class="XM430-W350" pos="0 0 -0.08"/>

        <body name="l_forearm" pos="0 0 -0.1">
          <joint name="l_elbow_pitch" class="XM430-W350" axis="0 1 0"/>
          <!-- forearm frame 0.03 + hand plate 0.01 kg -->
          <geom name="l_forearm" type="capsule" fromto="0 0 -0.012 0 0 -0.08" size="0.017"
                mass="0.03"/>
          <geom name="l_hand" type="box" pos="0 0 -0.112" size="0.018 0.009 0.025" mass="0.01"
                material="accent"/>
          <!-- palm centre on the hand's inner face; site z axis points out of the palm -->
          <site name="l_hand" pos="0 -0.009 -0.112" zaxis="0 -1 0"/>
        </body>
      </body>

      <body name="r_upper_arm" pos="0 -0.1 0.12">
        <joint name="r_shoulder_pitch" class="XM430-W350" axis="0 1 0"/>
        <joint name="r_shoulder_roll" class="XM430-W350" axis="1 0 0"/>
        <site name="r_shoulder"/>
        <!-- frame 0.03 kg -->
        <geom name="r_upper_arm" type="capsule" fromto="0 0 -0.015 0 0 -0.085" size="0.02"
              mass="0.03"/>
        <geom name="srv_r_shoulder_roll" class="XM430-W350" pos="0 0 -0.012"/>
        <geom name="srv_r_elbow_pitch" class="XM430-W350" pos="0 0 -0.08"/>

        <body name="r_forearm" pos="0 0 -0.1">
          <joint name="r_elbow_pitch" class="XM430-W350" axis="0 1 0"/>
          <!-- forearm frame 0.03 + hand plate 0.01 kg -->
          <geom name="r_forearm" type="capsule" fromto="0 0 -0.012 0 0 -0.08" size="0.017"
                mass="0.03"/>
          <geom name="r_hand" type="box" pos="0 0 -0.112" size="0.018 0.009 0.025" mass="0.01"
                material="accent"/>
          <!-- palm centre on the hand's inner face; site z axis points out of the palm -->
          <site name="r_hand" pos="0 0.009 -0.112" zaxis="0 1 0"/>
        </body>
      </body>

      <body name="l_thigh" pos="0 0.035 -0.035">
        <joint name="l_hip_yaw" class="XM430-W350" axis="0 0 1"/>
        <joint name="l_hip_roll" class="XM430-W350" axis="1 0 0"/>
        <joint name="l_hip_pitch" class="XM430-W350" axis="0 1 0"/>
        <!-- frame 0.06 kg -->
        <geom name="l_thigh" type="capsule" fromto="0 0 -0.02 0 0 -0.085" size="0.022" mass="0.06"/>
        <geom name="srv_l_hip_roll" class="XM430-W350" pos="0 0 0" size="0.02325 0.017 0.01425"/>
        <geom name="srv_l_hip_pitch" class="XM430-W350" pos="0 0 -0.028" size="0.01425 0.02325 0.017"/>
        <geom name="srv_l_knee_pitch" class="XM430-W350" pos="0 0 -0.088"/>

        <body name="l_shank" pos="0 0 -0.11">
          <joint name="l_knee_pitch" class="XM430-W350" axis="0 1 0"/>
          <!-- frame 0.04 kg -->
          <geom name="l_shank" type="capsule" fromto="0 0 -0.018 0 0 -0.085" size="0.02" mass="0.04"/>
          <geom name="srv_l_ankle_pitch" class="XM430-W350" pos="0 0 -0.088"/>

          <body name="l_foot" pos="0 0 -0.11">
            <joint name="l_ankle_pitch" class="XM430-W350" axis="0 1 0"/>
            <joint name="l_ankle_roll" class="XM430-W350" axis="1 0 0"/>
            <!-- sole plate 0.06 kg: 110 x 60 mm, 20 mm thick, sole at z = 0 -->
            <geom name="l_foot" class="sole" pos="0.008 0.008 -0.02" size="0.055 0.03 0.01" mass="0.06"/>
            <geom name="srv_l_ankle_roll" class="XM430-W350" pos="0 0 0.004" size="0.02325 0.017 0.01425"/>
            <site name="l_foot" pos="0.008 0.008 -0.03"/>
          </body>
        </body>
      </body>

      <body name="r_thigh" pos="0 -0.035 -0.035">
        <joint name="r_hip_yaw" class="XM430-W350" axis="0 0 1"/>
        <joint name="r_hip_roll" class="XM430-W350" axis="1 0 0"/>
        <joint name="r_hip_pitch" class="XM430-W350" axis="0 1 0"/>
        <!-- frame 0.06 kg -->
        <geom name="r_thigh" type="capsule" fromto="0 0 -0.02 0 0 -0.085" size="0.022" mass="0.06"/>
        <geom name="srv_r_hip_roll" class="XM430-W350" pos="0 0 0" size="0.02325 0.017 0.01425"/>
        <geom name="srv_r_hip_pitch" class="XM430-W350" pos="0 0 -0.028" size="0.01425 0.02325 0.017"/>
        <geom name="srv_r_knee_pitch" class="XM430-W350" pos="0 0 -0.088"/>

        <body name="r_shank" pos="0 0 -0.11">
          <joint name="r_knee_pitch" class="XM430-W350" axis="0 1 0"/>
          <!-- frame 0.04 kg -->
          <geom name="r_shank" type="capsule" fromto="0 0 -0.018 0 0 -0.085" size="0.02" mass="0.04"/>
          <geom name="srv_r_ankle_pitch" class="XM430-W350" pos="0 0 -0.088"/>

          <body name="r_foot" pos="0 0 -0.11">
            <joint name="r_ankle_pitch" class="XM430-W350" axis="0 1 0"/>
            <joint name="r_ankle_roll" class="XM430-W350" axis="1 0 0"/>
            <!-- sole plate 0.06 kg: 110 x 60 mm, 20 mm thick, sole at z = 0 -->
            <geom name="r_foot" class="sole" pos="0.008 -0.008 -0.02" size="0.055 0.03 0.01" mass="0.06"/>
            <geom name="srv_r_ankle_roll" class="XM430-W350" pos="0 0 0.004" size="0.02325 0.017 0.01425"/>
            <site name="r_foot" pos="0.008 -0.008 -0.03"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- None needed: the one-piece trunk leaves no short intermediate link whose neighbours
         touch by design (checked by sampling joint space within the TOML limits); parent-child
         pairs are filtered by MuJoCo, every other pair collides. -->
  </contact>

  <actuator>
    <motor name="neck_yaw" joint="neck_yaw" class="XM430-W350"/>
    <motor name="head_pitch" joint="head_pitch" class="XM430-W350"/>
    <motor name="l_shoulder_pitch" joint="l_shoulder_pitch" class="XM430-W350"/>
    <motor name="l_shoulder_roll" joint="l_shoulder_roll" class="XM430-W350"/>
    <motor name="l_elbow_pitch" joint="l_elbow_pitch" class="XM430-W350"/>
    <motor name="r_shoulder_pitch" joint="r_shoulder_pitch" class="XM430-W350"/>
    <motor name="r_shoulder_roll" joint="r_shoulder_roll" class="XM430-W350"/>
    <motor name="r_elbow_pitch" joint="r_elbow_pitch" class="XM430-W350"/>
    <motor name="l_hip_yaw" joint="l_hip_yaw" class="XM430-W350"/>
    <motor name="l_hip_roll" joint="l_hip_roll" class="XM430-W350"/>
    <motor name="l_hip_pitch" joint="l_hip_pitch" class="XM430-W350"/>
    <motor name="l_knee_pitch" joint="l_knee_pitch" class="XM430-W350"/>
    <motor name="l_ankle_pitch" joint="l_ankle_pitch" class="XM430-W350"/>
    <motor name="l_ankle_roll" joint="l_ankle_roll" class="XM430-W350"/>
    <motor name="r_hip_yaw" joint="r_hip_yaw" class="XM430-W350"/>
    <motor name="r_hip_roll" joint="r_hip_roll" class="XM430-W350"/>
    <motor name="r_hip_pitch" joint="r_hip_pitch" class="XM430-W350"/>
    <motor name="r_knee_pitch" joint="r_knee_pitch" class="XM430-W350"/>
    <motor name="r_ankle_pitch" joint="r_ankle_pitch" class="XM430-W350"/>
    <motor name="r_ankle_roll" joint="r_ankle_roll" class="XM430-W350"/>
  </actuator>

  <keyframe>
    <key name="stand" qpos="0 0 0.285 1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
