<!-- xr1_bimanual: a mobile bimanual robot made of simple shapes for the xr1 project.
     Robot only (no floor, no keyframes, no free bodies): include it from a scene.
     One joint per body (Pinocchio's buildModelFromMJCF merges several joints of one body) and an
     explicit inertial on every body (inertiafromgeom gives Pinocchio zero masses).
     Names are the contract of docs/ARCHITECTURE.md; see README.md beside this file. -->
<mujoco model="xr1_bimanual">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.002"/>

  <default>
    <default class="xr1">
      <!-- robot geoms collide with the world (bit 0) but never with each other -->
      <geom contype="2" conaffinity="1" condim="3" friction="1.0 0.01 0.001"/>
      <joint damping="0.5" armature="0.01"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="link">
        <geom group="3"/>
      </default>
      <default class="base">
        <joint damping="0" armature="0"/>
      </default>
      <default class="lift">
        <joint type="slide" axis="0 0 1" damping="50" armature="1"/>
        <position kp="60000" kv="3000" forcerange="-1500 1500" inheritrange="1"/>
      </default>
      <default class="waist">
        <joint damping="5" armature="0.2"/>
        <position kp="5000" kv="200" forcerange="-300 300" inheritrange="1"/>
      </default>
      <default class="head">
        <joint damping="0.5" armature="0.01"/>
        <position kp="200" kv="4" forcerange="-20 20" inheritrange="1"/>
      </default>
      <default class="shoulder">
        <joint damping="2" armature="0.1"/>
        <position kp="5000" kv="100" forcerange="-250 250" inheritrange="1"/>
      </default>
      <default class="upper">
        <joint damping="1" armature="0.05"/>
        <position kp="3000" kv="50" forcerange="-150 150" inheritrange="1"/>
      </default>
      <default class="wrist">
        <joint damping="0.1" armature="0.02"/>
        <position kp="600" kv="5" forcerange="-40 40" inheritrange="1"/>
      </default>
      <default class="finger">
        <joint type="slide" damping="2" armature="0.01"/>
        <position kp="800" kv="15" forcerange="-40 40" inheritrange="1"/>
        <!-- finger pads: high friction, torsional friction too, so a 4.5 cm cube does not slip -->
        <default class="pad">
          <geom type="box" size="0.035 0.006 0.012" condim="4" friction="1.5 0.02 0.001"
                solref="0.01 1" solimp="0.95 0.99 0.001" priority="1" rgba="0.15 0.15 0.15 1"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- planar base: slide x, slide y (world axes), then yaw. The base is velocity-driven; a twist
         given in the base frame is rotated by base_yaw into world x/y by the sim. -->
    <body name="base_x_link" childclass="xr1">
      <inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
      <joint name="base_x" class="base" type="slide" axis="1 0 0"/>
      <body name="base_y_link">
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
        <joint name="base_y" class="base" type="slide" axis="0 1 0"/>
        <body name="base_link">
          <inertial pos="0 0 0.12" mass="40" diaginertia="1.0 1.2 1.8"/>
          <joint name="base_yaw" class="base" type="hinge" axis="0 0 1"/>
          <site name="base_link" pos="0 0 0" size="0.01" group="4" rgba="0 0 1 1"/>
          <!-- 2 cm floor clearance: the base rides on its joints, not on contacts -->
          <geom name="base_body" type="box" pos="0 0 0.12" size="0.25 0.22 0.10" rgba="0.2 0.2 0.22 1"/>
          <body name="torso_link" pos="0 0 0.25" gravcomp="1">
            <inertial pos="0 0 0.3" mass="8" diaginertia="0.3 0.3 0.05"/>
            <joint name="torso_lift" class="lift" range="0 0.3"/>
            <geom name="torso_column" type="box" pos="0 0 0.3" size="0.07 0.09 0.3" rgba="0.7 0.7 0.72 1"/>
            <body name="waist_link" pos="0 0 0.65" gravcomp="1">
              <inertial pos="0 0 0.15" mass="6" diaginertia="0.12 0.08 0.1"/>
              <joint name="waist_yaw" class="waist" type="hinge" axis="0 0 1" range="-1.5 1.5"/>
              <geom name="chest" type="box" pos="0 0 0.14" size="0.09 0.17 0.12" rgba="0.85 0.85 0.88 1"/>
              <body name="head_pan_link" pos="0 0 0.3" gravcomp="1">
                <inertial pos="0 0 0.05" mass="0.5" diaginertia="0.001 0.001 0.001"/>
                <joint name="head_pan" class="head" type="hinge" axis="0 0 1" range="-1.3 1.3"/>
                <geom class="visual" type="cylinder" pos="0 0 0.05" size="0.025 0.05" rgba="0.3 0.3 0.35 1"/>
                <body name="head_tilt_link" pos="0 0 0.13" gravcomp="1">
                  <inertial pos="0.02 0 0" mass="1.0" diaginertia="0.004 0.004 0.004"/>
                  <!-- positive tilt looks down -->
                  <joint name="head_tilt" class="head" type="hinge" axis="0 1 0" range="-0.6 0.8"/>
                  <geom name="head" type="box" pos="0.01 0 0" size="0.07 0.1 0.07" rgba="0.85 0.85 0.88 1"/>
                  <!-- OpenGL axes (look along -z, +y up), pitched 0.8 rad down: sees the table at tilt 0 -->
                  <camera name="ego_camera" pos="0.085 0 0" xyaxes="0 -1 0 0.7174 0 0.6967" fovy="70"/>
                </body>
              </body>

        <!-- left arm: zero pose points forward (+x). Axes: 1 pitch(y) 2 yaw(z) 3 roll(x) 4 elbow pitch(y)
             5 roll(x) 6 wrist pitch(y) 7 roll(x); shoulder (1-3) and wrist (5-7) are spherical. -->
        <body name="left_arm_link1" pos="0.08 0.22 0.15" gravcomp="1">
          <inertial pos="0 0 0" mass="1.5" diaginertia="0.004 0.004 0.004"/>
          <joint name="left_arm_joint1" class="shoulder" axis="0 1 0" range="-2.0 2.6"/>
          <geom class="visual" type="sphere" size="0.06" rgba="0.3 0.3 0.35 1"/>
          <body name="left_arm_link2" gravcomp="1">
            <inertial pos="0 0 0" mass="1.0" diaginertia="0.003 0.003 0.003"/>
            <joint name="left_arm_joint2" class="shoulder" axis="0 0 1" range="-1.8 1.8"/>
            <body name="left_arm_link3" gravcomp="1">
              <inertial pos="0.2 0 0" mass="2.0" diaginertia="0.003 0.026 0.026"/>
              <joint name="left_arm_joint3" class="upper" axis="1 0 0" range="-2.8 2.8"/>
              <geom class="link" type="capsule" fromto="0.05 0 0 0.36 0 0" size="0.045" rgba="0.85 0.85 0.88 1"/>
              <body name="left_arm_link4" pos="0.40 0 0" gravcomp="1">
                <inertial pos="0 0 0" mass="1.0" diaginertia="0.002 0.002 0.002"/>
                <joint name="left_arm_joint4" class="upper" axis="0 1 0" range="-2.8 0.1"/>
                <geom class="visual" type="cylinder" fromto="0 -0.045 0 0 0.045 0" size="0.045" rgba="0.3 0.3 0.35 1"/>
                <body name="left_arm_link5" gravcomp="1">
                  <inertial pos="0.18 0 0" mass="1.4" diaginertia="0.002 0.015 0.015"/>
                  <joint name="left_arm_joint5" class="wrist" axis="1 0 0" range="-2.8 2.8"/>
                  <geom class="link" type="capsule" fromto="0.05 0 0 0.34 0 0" size="0.038" rgba="0.85 0.85 0.88 1"/>
                  <body name="left_arm_link6" pos="0.38 0 0" gravcomp="1">
                    <inertial pos="0 0 0" mass="0.6" diaginertia="0.0008 0.0008 0.0008"/>
                    <joint name="left_arm_joint6" class="wrist" axis="0 1 0" range="-2.6 2.6"/>
                    <geom class="visual" type="cylinder" fromto="0 -0.035 0 0 0.035 0" size="0.035" rgba="0.3 0.3 0.35 1"/>
                    <body name="left_arm_link7" gravcomp="1">
                      <inertial pos="0.05 0 0" mass="0.6" diaginertia="0.0008 0.0012 0.0012"/>
                      <joint name="left_arm_joint7" class="wrist" axis="1 0 0" range="-2.9 2.9"/>
                      <!-- hand: palm, then two fingers closing along the link's y axis -->
                      <geom class="link" type="box" pos="0.055 0 0" size="0.03 0.06 0.03" rgba="0.25 0.25 0.28 1"/>
                      <!-- UMI EE frame: origin between the closed fingertips, +z approach (= link +x),
                           +x closing axis (= link +y), +y = z cross x (= link +z) -->
                      <site name="left_ee" pos="0.15 0 0" xyaxes="0 1 0 0 0 1" size="0.006" group="4" rgba="1 0.2 0.2 1"/>
                      <camera name="left_wrist_camera" pos="0.095 0 0.065" xyaxes="0 -1 0 0.2955 0 0.9553" fovy="75"/>
                      <!-- second finger (mimic, half the opening), carrying the commanded finger, so
                           the joint left_gripper is exactly the finger opening in m -->
                      <body name="left_finger_mimic" pos="0.09 0 0" gravcomp="1">
                        <inertial pos="0.035 0.006 0" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>
                        <joint name="left_gripper_mimic" class="finger" axis="0 1 0" range="0 0.045"/>
                        <geom class="pad" pos="0.035 0.006 0"/>
                        <body name="left_finger" gravcomp="1">
                          <inertial pos="0.035 -0.006 0" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>
                          <joint name="left_gripper" class="finger" axis="0 -1 0" range="0 0.09"/>
                          <geom class="pad" pos="0.035 -0.006 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>

        <!-- right arm: zero pose points forward (+x). Axes: 1 pitch(y) 2 yaw(z) 3 roll(x) 4 elbow pitch(y)
             5 roll(x) 6 wrist pitch(y) 7 roll(x); shoulder (1-3) and wrist (5-7) are spherical. -->
        <body name="right_arm_link1" pos="0.08 -0.22 0.15" gravcomp="1">
          <inertial pos="0 0 0" mass="1.5" diaginertia="0.004 0.004 0.004"/>
          <joint name="right_arm_joint1" class="shoulder" axis="0 1 0" range="-2.0 2.6"/>
          <geom class="visual" type="sphere" size="0.06" rgba="0.3 0.3 0.35 1"/>
          <body name="right_arm_link2" gravcomp="1">
            <inertial pos="0 0 0" mass="1.0" diaginertia="0.003 0.003 0.003"/>
            <joint name="right_arm_joint2" class="shoulder" axis="0 0 1" range="-1.8 1.8"/>
            <body name="right_arm_link3" gravcomp="1">
              <inertial pos="0.2 0 0" mass="2.0" diaginertia="0.003 0.026 0.026"/>
              <joint name="right_arm_joint3" class="upper" axis="1 0 0" range="-2.8 2.8"/>
              <geom class="link" type="capsule" fromto="0.05 0 0 0.36 0 0" size="0.045" rgba="0.85 0.85 0.88 1"/>
              <body name="right_arm_link4" pos="0.40 0 0" gravcomp="1">
                <inertial pos="0 0 0" mass="1.0" diaginertia="0.002 0.002 0.002"/>
                <joint name="right_arm_joint4" class="upper" axis="0 1 0" range="-2.8 0.1"/>
                <geom class="visual" type="cylinder" fromto="0 -0.045 0 0 0.045 0" size="0.045" rgba="0.3 0.3 0.35 1"/>
                <body name="right_arm_link5" gravcomp="1">
                  <inertial pos="0.18 0 0" mass="1.4" diaginertia="0.002 0.015 0.015"/>
                  <joint name="right_arm_joint5" class="wrist" axis="1 0 0" range="-2.8 2.8"/>
                  <geom class="link" type="capsule" fromto="0.05 0 0 0.34 0 0" size="0.038" rgba="0.85 0.85 0.88 1"/>
                  <body name="right_arm_link6" pos="0.38 0 0" gravcomp="1">
                    <inertial pos="0 0 0" mass="0.6" diaginertia="0.0008 0.0008 0.0008"/>
                    <joint name="right_arm_joint6" class="wrist" axis="0 1 0" range="-2.6 2.6"/>
                    <geom class="visual" type="cylinder" fromto="0 -0.035 0 0 0.035 0" size="0.035" rgba="0.3 0.3 0.35 1"/>
                    <body name="right_arm_link7" gravcomp="1">
                      <inertial pos="0.05 0 0" mass="0.6" diaginertia="0.0008 0.0012 0.0012"/>
                      <joint name="right_arm_joint7" class="wrist" axis="1 0 0" range="-2.9 2.9"/>
                      <!-- hand: palm, then two fingers closing along the link's y axis -->
                      <geom class="link" type="box" pos="0.055 0 0" size="0.03 0.06 0.03" rgba="0.25 0.25 0.28 1"/>
                      <!-- UMI EE frame: origin between the closed fingertips, +z approach (= link +x),
                           +x closing axis (= link +y), +y = z cross x (= link +z) -->
                      <site name="right_ee" pos="0.15 0 0" xyaxes="0 1 0 0 0 1" size="0.006" group="4" rgba="1 0.2 0.2 1"/>
                      <camera name="right_wrist_camera" pos="0.095 0 0.065" xyaxes="0 -1 0 0.2955 0 0.9553" fovy="75"/>
                      <!-- second finger (mimic, half the opening), carrying the commanded finger, so
                           the joint right_gripper is exactly the finger opening in m -->
                      <body name="right_finger_mimic" pos="0.09 0 0" gravcomp="1">
                        <inertial pos="0.035 0.006 0" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>
                        <joint name="right_gripper_mimic" class="finger" axis="0 1 0" range="0 0.045"/>
                        <geom class="pad" pos="0.035 0.006 0"/>
                        <body name="right_finger" gravcomp="1">
                          <inertial pos="0.035 -0.006 0" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>
                          <joint name="right_gripper" class="finger" axis="0 -1 0" range="0 0.09"/>
                          <geom class="pad" pos="0.035 -0.006 0"/>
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
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- the second finger follows at half the opening, which keeps the fingers centred -->
    <joint name="left_gripper_mimic" joint1="left_gripper_mimic" joint2="left_gripper" polycoef="0 0.5 0 0 0" solref="0.005 1"/>
    <joint name="right_gripper_mimic" joint1="right_gripper_mimic" joint2="right_gripper" polycoef="0 0.5 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <!-- the base: velocity actuators on the world-frame joints; ctrl = world-frame velocity -->
    <velocity name="base_x" joint="base_x" class="xr1" kv="4000" forcerange="-3000 3000" ctrlrange="-1 1"/>
    <velocity name="base_y" joint="base_y" class="xr1" kv="4000" forcerange="-3000 3000" ctrlrange="-1 1"/>
    <velocity name="base_yaw" joint="base_yaw" class="xr1" kv="400" forcerange="-400 400" ctrlrange="-1.5 1.5"/>
    <position name="torso_lift" joint="torso_lift" class="lift"/>
    <position name="waist_yaw" joint="waist_yaw" class="waist"/>
    <position name="head_pan" joint="head_pan" class="head"/>
    <position name="head_tilt" joint="head_tilt" class="head"/>

    <position name="left_arm_joint1" joint="left_arm_joint1" class="shoulder"/>
    <position name="left_arm_joint2" joint="left_arm_joint2" class="shoulder"/>
    <position name="left_arm_joint3" joint="left_arm_joint3" class="upper"/>
    <position name="left_arm_joint4" joint="left_arm_joint4" class="upper"/>
    <position name="left_arm_joint5" joint="left_arm_joint5" class="wrist"/>
    <position name="left_arm_joint6" joint="left_arm_joint6" class="wrist"/>
    <position name="left_arm_joint7" joint="left_arm_joint7" class="wrist"/>
    <position name="left_gripper" joint="left_gripper" class="finger"/>

    <position name="right_arm_joint1" joint="right_arm_joint1" class="shoulder"/>
    <position name="right_arm_joint2" joint="right_arm_joint2" class="shoulder"/>
    <position name="right_arm_joint3" joint="right_arm_joint3" class="upper"/>
    <position name="right_arm_joint4" joint="right_arm_joint4" class="upper"/>
    <position name="right_arm_joint5" joint="right_arm_joint5" class="wrist"/>
    <position name="right_arm_joint6" joint="right_arm_joint6" class="wrist"/>
    <position name="right_arm_joint7" joint="right_arm_joint7" class="wrist"/>
    <position name="right_gripper" joint="right_gripper" class="finger"/>
  </actuator>
</mujoco>
