<!--
  aer_torso: the upper body of aer_humanoid (spine, neck/head, collars, arms: 27 hinge joints)
  on a FIXED pelvis at the humanoid's standing height (pelvis origin z = 0.335 m). No legs, no
  free joint: a bench robot for rehearsing upper-body expression (thesis 7.5 / 7.7 on MuJoCo).

  The joints are exactly those of configs/robots/aer_torso.toml, in the same order (the
  depth-first order of the body tree). The bodies from "abdomen" upward are a verbatim copy of
  sim/models/aer_humanoid.xml (tests/test_robot_models.py checks that masses, inertias, joint
  axes and dynamics agree); edit both together. Joint limits are NOT here: the TOML is their
  one source of truth, applied by sim.models.load_robot_model.

  Conventions as in aer_humanoid.xml: all body frames aligned with the world at the zero pose
  (x forward, y left, z up); *_pitch about y, *_roll about x, *_yaw about z; right-hand rule.
  The servo, damping, armature, friction and mass figures and their sources are documented in
  the defaults below and in docs/robots.md.
-->
<mujoco model="aer_torso">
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
    <camera name="front" mode="fixed" pos="1.5 0 0.45" xyaxes="0 1 0 0 0 1"/>
    <camera name="side" mode="fixed" pos="0 1.5 0.45" xyaxes="-1 0 0 0 0 1"/>
    <!-- the bench post the pelvis is bolted to: visual only -->
    <geom name="post" type="cylinder" fromto="0 0 0 0 0 0.305" size="0.02" contype="0"
          conaffinity="0" material="servo"/>
    <geom name="post_base" type="cylinder" fromto="0 0 0 0 0 0.01" size="0.12" contype="0"
          conaffinity="0" material="servo"/>

    <body name="pelvis" pos="0 0 0.335">
      <!-- fixed to the world: no joint; mass only matters for reaction forces at the post -->
      <geom name="pelvis" type="box" size="0.045 0.075 0.03" mass="0.12"/>
      <geom name="srv_abdomen_pitch" class="XM430-W350" pos="0 0 0.012" size="0.02325 0.017 0.01425"/>

      <!-- ===================== upper body (identical in aer_humanoid.xml) ===================== -->
      <body name="abdomen" pos="0 0 0.045">
        <joint name="abdomen_pitch" class="XM430-W350" axis="0 1 0"/>
        <joint name="abdomen_roll" class="XM430-W350" axis="1 0 0"/>
        <joint name="abdomen_yaw" class="XM430-W350" axis="0 0 1"/>
        <!-- frame 0.05 kg -->
        <geom name="abdomen" type="box" pos="0 0 0.03" size="0.035 0.055 0.028" mass="0.05"/>
        <geom name="srv_abdomen_roll" class="XM430-W350" pos="0 0.025 0.028"/>
        <geom name="srv_abdomen_yaw" class="XM430-W350" pos="0 -0.025 0.028"/>
        <geom name="srv_chest_pitch" class="XM430-W350" pos="0 0 0.05" size="0.02325 0.017 0.01425"/>

        <body name="chest" pos="0 0 0.065">
          <joint name="chest_pitch" class="XM430-W350" axis="0 1 0"/>
          <joint name="chest_roll" class="XM430-W350" axis="1 0 0"/>
          <!-- frame 0.15 + controller board 0.10 + 3S LiPo battery 0.11 + power hub/U2D2 0.03 -->
          <geom name="chest" type="box" pos="0 0 0.065" size="0.05 0.075 0.06" mass="0.39"/>
          <site name="torso" pos="0 0 0.06"/>
          <geom name="srv_chest_roll" class="XM430-W350" pos="0 0 0.02" size="0.02325 0.017 0.01425"/>
          <geom name="srv_neck_yaw" class="XL430-W250" pos="0 0 0.1"/>
          <geom name="srv_l_collar_yaw" class="XL430-W250" pos="0 0.045 0.085"/>
          <geom name="srv_r_collar_yaw" class="XL430-W250" pos="0 -0.045 0.085"/>

          <body name="neck" pos="0 0 0.13">
            <joint name="neck_yaw" class="XL430-W250" axis="0 0 1"/>
            <joint name="neck_pitch" class="XL430-W250" axis="0 1 0"/>
            <!-- frame 0.01 kg -->
            <geom name="neck" type="capsule" fromto="0 0 0.004 0 0 0.034" size="0.016" mass="0.01"/>
            <geom name="srv_neck_pitch" class="XL430-W250" pos="0 0 0.012" size="0.02325 0.01425 0.017"/>
            <geom name="srv_head_pitch" class="XL330-M288" pos="0 0 0.03" size="0.017 0.013 0.01"/>

            <body name="head" pos="0 0 0.04">
              <joint name="head_pitch" class="XL330-M288" axis="0 1 0"/>
              <joint name="head_roll" class="XL330-M288" axis="1 0 0"/>
              <!-- shell + camera 0.08 kg -->
              <geom name="head" type="box" pos="0.005 0 0.045" size="0.045 0.05 0.04" mass="0.08"/>
              <geom name="srv_head_roll" class="XL330-M288" pos="0 0 0.02"/>
              <geom name="l_eye" type="box" pos="0.05 0.02 0.05" size="0.002 0.008 0.006"
                    contype="0" conaffinity="0" group="1" material="eye" mass="0"/>
              <geom name="r_eye" type="box" pos="0.05 -0.02 0.05" size="0.002 0.008 0.006"
                    contype="0" conaffinity="0" group="1" material="eye" mass="0"/>
              <site name="head_gaze" pos="0.05 0 0.05"/>
            </body>
          </body>

          <body name="l_collar" pos="0 0.04 0.105">
            <joint name="l_collar_yaw" class="XL430-W250" axis="0 0 1"/>
            <joint name="l_collar_roll" class="XL430-W250" axis="1 0 0"/>
            <!-- frame 0.02 kg -->
            <geom name="l_collar" type="capsule" fromto="0 0.005 0 0 0.055 0" size="0.015" mass="0.02"
                  material="accent"/>
            <geom name="srv_l_collar_roll" class="XL430-W250" pos="0 0.02 0" size="0.01425 0.02325 0.017"/>
            <geom name="srv_l_shoulder_pitch" class="XM430-W350" pos="0 0.055 0" size="0.01425 0.02325 0.017"/>

            <body name="l_upper_arm" pos="0 0.07 0">
              <joint name="l_shoulder_pitch" class="XM430-W350" axis="0 1 0"/>
              <joint name="l_shoulder_roll" class="XM430-W350" axis="1 0 0"/>
              <joint name="l_shoulder_yaw" class="XL430-W250" axis="0 0 1"/>
              <site name="l_shoulder"/>
              <!-- frame 0.04 kg -->
              <geom name="l_upper_arm" type="capsule" fromto="0 0 -0.015 0 0 -0.095" size="0.02"
                    mass="0.04"/>
              <geom name="srv_l_shoulder_roll" class="XM430-W350" pos="0 0 -0.015"/>
              <geom name="srv_l_shoulder_yaw" class="XL430-W250" pos="0 0 -0.05"/>
              <geom name="srv_l_elbow_pitch" class="XL430-W250" pos="0 0 -0.09"/>

              <body name="l_forearm" pos="0 0 -0.11">
                <joint name="l_elbow_pitch" class="XL430-W250" axis="0 1 0"/>
                <joint name="l_forearm_yaw" class="XL330-M288" axis="0 0 1"/>
                <!-- frame 0.03 kg -->
                <geom name="l_forearm" type="capsule" fromto="0 0 -0.012 0 0 -0.075" size="0.017"
                      mass="0.03"/>
                <geom name="srv_l_forearm_yaw" class="XL330-M288" pos="0 0 -0.025"/>
                <geom name="srv_l_wrist_pitch" class="XL330-M288" pos="0 0 -0.07"/>

                <body name="l_hand" pos="0 0 -0.09">
                  <joint name="l_wrist_pitch" class="XL330-M288" axis="0 1 0"/>
                  <joint name="l_wrist_roll" class="XL330-M288" axis="1 0 0"/>
                  <!-- hand plate 0.03 kg -->
                  <geom name="l_hand" type="box" pos="0 0 -0.04" size="0.02 0.009 0.03" mass="0.03"
                        material="accent"/>
                  <geom name="srv_l_wrist_roll" class="XL330-M288" pos="0 0 -0.012" size="0.017 0.01 0.013"/>
                  <!-- palm centre on the hand's inner face; site z axis points out of the palm -->
                  <site name="l_hand" pos="0 -0.009 -0.04" zaxis="0 -1 0"/>
                </body>
              </body>
            </body>
          </body>

          <body name="r_collar" pos="0 -0.04 0.105">
            <joint name="r_collar_yaw" class="XL430-W250" axis="0 0 1"/>
            <joint name="r_collar_roll" class="XL430-W250" axis="1 0 0"/>
            <geom name="r_collar" type="capsule" fromto="0 -0.005 0 0 -0.055 0" size="0.015" mass="0.02"
                  material="accent"/>
            <geom name="srv_r_collar_roll" class="XL430-W250" pos="0 -0.02 0" size="0.01425 0.02325 0.017"/>
            <geom name="srv_r_shoulder_pitch" class="XM430-W350" pos="0 -0.055 0" size="0.01425 0.02325 0.017"/>

            <body name="r_upper_arm" pos="0 -0.07 0">
              <joint name="r_shoulder_pitch" class="XM430-W350" axis="0 1 0"/>
              <joint name="r_shoulder_roll" class="XM430-W350" axis="1 0 0"/>
              <joint name="r_shoulder_yaw" class="XL430-W250" axis="0 0 1"/>
              <site name="r_shoulder"/>
              <geom name="r_upper_arm" type="capsule" fromto="0 0 -0.015 0 0 -0.095" size="0.02"
                    mass="0.04"/>
              <geom name="srv_r_shoulder_roll" class="XM430-W350" pos="0 0 -0.015"/>
              <geom name="srv_r_shoulder_yaw" class="XL430-W250" pos="0 0 -0.05"/>
              <geom name="srv_r_elbow_pitch" class="XL430-W250" pos="0 0 -0.09"/>

              <body name="r_forearm" pos="0 0 -0.11">
                <joint name="r_elbow_pitch" class="XL430-W250" axis="0 1 0"/>
                <joint name="r_forearm_yaw" class="XL330-M288" axis="0 0 1"/>
                <geom name="r_forearm" type="capsule" fromto="0 0 -0.012 0 0 -0.075" size="0.017"
                      mass="0.03"/>
                <geom name="srv_r_forearm_yaw" class="XL330-M288" pos="0 0 -0.025"/>
                <geom name="srv_r_wrist_pitch" class="XL330-M288" pos="0 0 -0.07"/>

                <body name="r_hand" pos="0 0 -0.09">
                  <joint name="r_wrist_pitch" class="XL330-M288" axis="0 1 0"/>
                  <joint name="r_wrist_roll" class="XL330-M288" axis="1 0 0"/>
                  <geom name="r_hand" type="box" pos="0 0 -0.04" size="0.02 0.009 0.03" mass="0.03"
                        material="accent"/>
                  <geom name="srv_r_wrist_roll" class="XL330-M288" pos="0 0 -0.012" size="0.017 0.01 0.013"/>
                  <site name="r_hand" pos="0 0.009 -0.04" zaxis="0 1 0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- =================================== end upper body =================================== -->
    </body>
  </worldbody>

  <contact>
    <!-- Links around a short intermediate link touch at the combined limits by design: the
         chest's lower edge meets the pelvis when abdomen and chest pitch together (6.5 cm
         abdomen), and the head's chin meets the chest top in a full neck + head nod (4 cm neck).
         Parent-child pairs are filtered by MuJoCo already; every other pair collides (arms
         against the torso or the head are real self-collisions). -->
    <exclude name="pelvis_chest" body1="pelvis" body2="chest"/>
    <exclude name="chest_head" body1="chest" body2="head"/>
  </contact>

  <actuator>
    <motor name="abdomen_pitch" joint="abdomen_pitch" class="XM430-W350"/>
    <motor name="abdomen_roll" joint="abdomen_roll" class="XM430-W350"/>
    <motor name="abdomen_yaw" joint="abdomen_yaw" class="XM430-W350"/>
    <motor name="chest_pitch" joint="chest_pitch" class="XM430-W350"/>
    <motor name="chest_roll" joint="chest_roll" class="XM430-W350"/>
    <motor name="neck_yaw" joint="neck_yaw" class="XL430-W250"/>
    <motor name="neck_pitch" joint="neck_pitch" class="XL430-W250"/>
    <motor name="head_pitch" joint="head_pitch" class="XL330-M288"/>
    <motor name="head_roll" joint="head_roll" class="XL330-M288"/>
    <motor name="l_collar_yaw" joint="l_collar_yaw" class="XL430-W250"/>
    <motor name="l_collar_roll" joint="l_collar_roll" class="XL430-W250"/>
    <motor name="l_shoulder_pitch" joint="l_shoulder_pitch" class="XM430-W350"/>
    <motor name="l_shoulder_roll" joint="l_shoulder_roll" class="XM430-W350"/>
    <motor name="l_shoulder_yaw" joint="l_shoulder_yaw" class="XL430-W250"/>
    <motor name="l_elbow_pitch" joint="l_elbow_pitch" class="XL430-W250"/>
    <motor name="l_forearm_yaw" joint="l_forearm_yaw" class="XL330-M288"/>
    <motor name="l_wrist_pitch" joint="l_wrist_pitch" class="XL330-M288"/>
    <motor name="l_wrist_roll" joint="l_wrist_roll" class="XL330-M288"/>
    <motor name="r_collar_yaw" joint="r_collar_yaw" class="XL430-W250"/>
    <motor name="r_collar_roll" joint="r_collar_roll" class="XL430-W250"/>
    <motor name="r_shoulder_pitch" joint="r_shoulder_pitch" class="XM430-W350"/>
    <motor name="r_shoulder_roll" joint="r_shoulder_roll" class="XM430-W350"/>
    <motor name="r_shoulder_yaw" joint="r_shoulder_yaw" class="XL430-W250"/>
    <motor name="r_elbow_pitch" joint="r_elbow_pitch" class="XL430-W250"/>
    <motor name="r_forearm_yaw" joint="r_forearm_yaw" class="XL330-M288"/>
    <motor name="r_wrist_pitch" joint="r_wrist_pitch" class="XL330-M288"/>
    <motor name="r_wrist_roll" joint="r_wrist_roll" class="XL330-M288"/>
  </actuator>

  <keyframe>
    <key name="stand" qpos="0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
