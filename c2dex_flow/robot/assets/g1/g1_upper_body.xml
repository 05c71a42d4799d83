<!--
  Unitree G1 (29 DoF) upper body for arm IK and collision checks: pelvis fixed (the robot base
  frame), waist yaw/roll/pitch, both arms down to the wrist yaw links. No hands: the project's
  Inspire hand is mounted by c2dex_flow.robot.arm.g1.

  Derived from unitreerobotics/unitree_mujoco, unitree_robots/g1/g1_29dof.xml at commit
  c598f103acb87a5fd3de7c9037f4dab6aa7f232b, BSD-3-Clause,
  Copyright (c) 2016-2024 HangZhou YuShu TECHNOLOGY CO.,LTD. ("Unitree Robotics"); see LICENSE
  and README.md in this folder. Copied: body frames, joint axes and ranges, inertials, joint
  defaults, the shoulder-pitch cylinders. Changed: the free joint, legs, rubber hands, sensors,
  actuators and every mesh removed; the pelvis put at the origin; collision primitives (boxes,
  capsules, group 3) are our own, sized from the source meshes' bounding boxes.
-->
<mujoco model="g1_upper_body">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="torso_motor">
      <joint armature="0.01" damping="0.05" frictionloss="0.2"/>
    </default>
    <default class="arm_motor">
      <joint armature="0.01" damping="0.05" frictionloss="0.2"/>
    </default>
    <default class="wrist_motor">
      <joint armature="0.01" damping="0.05" frictionloss="0.1"/>
    </default>
  </default>

  <worldbody>
    <body name="pelvis">
      <inertial pos="0 0 -0.07605" quat="1 0 -0.000399148 0" mass="3.813" diaginertia="0.010549 0.0093089 0.0079184"/>
      <geom name="pelvis" size="0.06 0.068 0.077" pos="0.0015 0 -0.075" type="box" group="3" rgba="0.55 0.6 0.65 1"/>
      <geom name="left_thigh" size="0.06 0.140322" pos="0 0.1095 -0.3" quat="0.999426 0.0338702 0 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
      <geom name="right_thigh" size="0.06 0.140322" pos="0 -0.1095 -0.3" quat="0.999426 -0.0338702 0 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
      <body name="waist_yaw_link">
        <inertial pos="0.003964 0 0.018769" quat="-0.0178291 0.628464 0.0282471 0.777121" mass="0.244" diaginertia="0.000158561 0.000124229 9.67669e-05"/>
        <joint name="waist_yaw_joint" class="torso_motor" range="-2.618 2.618" actuatorfrcrange="-88 88"/>
        <body name="waist_roll_link" pos="-0.0039635 0 0.035">
          <inertial pos="0 -0.000236 0.010111" quat="0.99979 0.020492 0 0" mass="0.047" diaginertia="7.515e-06 6.40206e-06 3.98394e-06"/>
          <joint name="waist_roll_joint" class="torso_motor" range="-0.52 0.52" actuatorfrcrange="-50 50" axis="1 0 0"/>
          <body name="torso_link" pos="0 0 0.019">
            <inertial pos="0.00331658 0.000261533 0.179856" quat="0.999831 0.000376204 0.0179895 -0.00377704" mass="9.598" diaginertia="0.12407 0.111951 0.0325382"/>
            <joint name="waist_pitch_joint" class="torso_motor" range="-0.52 0.52" actuatorfrcrange="-50 50" axis="0 1 0"/>
            <geom name="torso" size="0.0755 0.085 0.14" pos="0.0085 0 0.13" type="box" group="3" rgba="0.55 0.6 0.65 1"/>
            <geom name="head" size="0.07 0.078 0.103" pos="0.008 0 0.374" type="box" group="3" rgba="0.55 0.6 0.65 1"/>
            <body name="left_shoulder_pitch_link" pos="0.0039563 0.10022 0.23778" quat="0.990264 0.139201 1.38722e-05 -9.86868e-05">
              <inertial pos="0 0.035892 -0.011628" quat="0.654152 0.0130458 -0.326267 0.68225" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="left_shoulder_pitch_joint" class="arm_motor" range="-3.0892 2.6704" actuatorfrcrange="-25 25" axis="0 1 0"/>
              <geom name="left_shoulder_pitch_link_cyl" size="0.03 0.025" pos="0 0.04 -0.01" quat="0.707107 0 0.707107 0" type="cylinder" group="3" rgba="0.7 0.7 0.7 1"/>
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" quat="0.990268 -0.139172 0 0">
                <inertial pos="-0.000227 0.00727 -0.063243" quat="0.701256 -0.0196223 -0.00710317 0.712604" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="left_shoulder_roll_joint" class="arm_motor" range="-1.5882 2.2515" actuatorfrcrange="-25 25" axis="1 0 0"/>
                <geom name="left_upper_arm_a" size="0.037 0.025" pos="-0.002 0.004 -0.06" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032">
                  <inertial pos="0.010773 -0.002949 -0.072009" quat="0.716879 -0.0964829 -0.0679942 0.687134" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="left_shoulder_yaw_joint" class="arm_motor" range="-2.618 2.618" actuatorfrcrange="-25 25"/>
                  <geom name="left_upper_arm_b" size="0.037 0.0326382" pos="0.009 0 -0.0425" quat="0.998941 0 -0.0460072 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 0.004454 -0.010062" quat="0.541765 0.636132 0.388821 0.388129" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="left_elbow_joint" class="arm_motor" range="-1.0472 2.0944" actuatorfrcrange="-25 25" axis="0 1 0"/>
                    <geom name="left_forearm" size="0.032 0.04" pos="0.04 0 -0.005" quat="0.707107 0 -0.707107 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                    <body name="left_wrist_roll_link" pos="0.1 0.00188791 -0.01">
                      <inertial pos="0.0171394 0.000537591 4.8864e-07" quat="0.575338 0.411667 -0.574906 0.411094" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="left_wrist_roll_joint" class="arm_motor" range="-1.97222 1.97222" actuatorfrcrange="-25 25" axis="1 0 0"/>
                      <geom name="left_wrist_roll" size="0.03 0.016" pos="0.028 0 0" quat="0.707107 0 -0.707107 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                      <body name="left_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 -0.00111685 -0.00111658" quat="0.249998 0.661363 0.293036 0.643608" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="left_wrist_pitch_joint" class="wrist_motor" range="-1.61443 1.61443" actuatorfrcrange="-5 5" axis="0 1 0"/>
                        <geom name="left_wrist_pitch" size="0.028 0.023" pos="0.023 0 0" quat="0.707107 0 -0.707107 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                        <body name="left_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 0.000191745 0.00161742" quat="0.510571 0.526295 0.468078 0.493188" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="left_wrist_yaw_joint" class="wrist_motor" range="-1.61443 1.61443" actuatorfrcrange="-5 5"/>
                          <geom name="left_wrist_yaw" size="0.03 0.015" pos="0.015 0 0" quat="0.707107 0 -0.707107 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="right_shoulder_pitch_link" pos="0.0039563 -0.10021 0.23778" quat="0.990264 -0.139201 1.38722e-05 9.86868e-05">
              <inertial pos="0 -0.035892 -0.011628" quat="0.68225 -0.326267 0.0130458 0.654152" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="right_shoulder_pitch_joint" class="arm_motor" range="-3.0892 2.6704" actuatorfrcrange="-25 25" axis="0 1 0"/>
              <geom name="right_shoulder_pitch_link_cyl" size="0.03 0.025" pos="0 -0.04 -0.01" quat="0.707107 0 0.707107 0" type="cylinder" group="3" rgba="0.7 0.7 0.7 1"/>
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" quat="0.990268 0.139172 0 0">
                <inertial pos="-0.000227 -0.00727 -0.063243" quat="0.712604 -0.00710317 -0.0196223 0.701256" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="right_shoulder_roll_joint" class="arm_motor" range="-2.2515 1.5882" actuatorfrcrange="-25 25" axis="1 0 0"/>
                <geom name="right_upper_arm_a" size="0.037 0.025" pos="-0.002 -0.004 -0.06" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032">
                  <inertial pos="0.010773 0.002949 -0.072009" quat="0.687134 -0.0679942 -0.0964829 0.716879" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="right_shoulder_yaw_joint" class="arm_motor" range="-2.618 2.618" actuatorfrcrange="-25 25"/>
                  <geom name="right_upper_arm_b" size="0.037 0.0326382" pos="0.009 0 -0.0425" quat="0.998941 0 -0.0460072 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 -0.004454 -0.010062" quat="0.388129 0.388821 0.636132 0.541765" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="right_elbow_joint" class="arm_motor" range="-1.0472 2.0944" actuatorfrcrange="-25 25" axis="0 1 0"/>
                    <geom name="right_forearm" size="0.032 0.04" pos="0.04 0 -0.005" quat="0.707107 0 -0.707107 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                    <body name="right_wrist_roll_link" pos="0.1 -0.00188791 -0.01">
                      <inertial pos="0.0171394 -0.000537591 4.8864e-07" quat="0.411667 0.575338 -0.411094 0.574906" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="right_wrist_roll_joint" class="arm_motor" range="-1.97222 1.97222" actuatorfrcrange="-25 25" axis="1 0 0"/>
                      <geom name="right_wrist_roll" size="0.03 0.016" pos="0.028 0 0" quat="0.707107 0 -0.707107 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                      <body name="right_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 0.00111685 -0.00111658" quat="0.643608 0.293036 0.661363 0.249998" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="right_wrist_pitch_joint" class="wrist_motor" range="-1.61443 1.61443" actuatorfrcrange="-5 5" axis="0 1 0"/>
                        <geom name="right_wrist_pitch" size="0.028 0.023" pos="0.023 0 0" quat="0.707107 0 -0.707107 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                        <body name="right_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 -0.000191745 0.00161742" quat="0.493188 0.468078 0.526295 0.510571" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="right_wrist_yaw_joint" class="wrist_motor" range="-1.61443 1.61443" actuatorfrcrange="-5 5"/>
                          <geom name="right_wrist_yaw" size="0.03 0.015" pos="0.015 0 0" quat="0.707107 0 -0.707107 0" type="capsule" group="3" rgba="0.55 0.6 0.65 1"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
