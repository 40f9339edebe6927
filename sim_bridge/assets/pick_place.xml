<!-- Pick-and-place task scene for the xr1 sim bridge: the robot (included unchanged), a table,
     a red and a green cube (4.5 cm, free joints) and a bin (mocap body, moved per episode).
     Names used by sim_bridge/task.py: <color>_cube, <color>_cube_free, bin, bin_interior,
     table_top. The table top is at z = 0.72 m; the robot base starts at the origin facing +x. -->
<mujoco model="xr1 pick_place">
  <include file="../../config/robots/xr1_bimanual/robot.xml"/>
  <statistic center="0.5 0 0.8" extent="1.6"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.35 0.35 0.35" specular="0 0 0"/>
    <quality shadowsize="0"/>
    <global azimuth="160" elevation="-25" offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture type="2d" name="floor" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="floor" texture="floor" texuniform="true" texrepeat="5 5"/>
    <material name="wood" rgba="0.55 0.42 0.3 1"/>
    <material name="bin" rgba="0.2 0.35 0.8 1"/>
  </asset>
  <default>
    <default class="table">
      <geom type="box" material="wood" friction="1 0.01 0.001"/>
    </default>
    <default class="bin">
      <geom type="box" material="bin" friction="0.8 0.01 0.001"/>
    </default>
    <default class="cube">
      <geom type="box" size="0.0225 0.0225 0.0225" mass="0.05" condim="4"
            friction="1.2 0.02 0.001" solref="0.01 1" solimp="0.95 0.99 0.001"/>
    </default>
  </default>
  <worldbody>
    <light name="key" pos="0.5 0 3" dir="0 0 -1" directional="true" castshadow="false"/>
    <light name="fill" pos="-1 1 2.5" dir="0.5 -0.3 -1" directional="true" castshadow="false"
           diffuse="0.3 0.3 0.3"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="floor"/>

    <!-- table: top 0.6 x 1.2 m, surface at z = 0.72, front edge at x = 0.32 -->
    <geom name="table_top" class="table" pos="0.62 0 0.70" size="0.3 0.6 0.02"/>
    <geom name="table_leg_fl" class="table" pos="0.35 0.57 0.34" size="0.025 0.025 0.34"/>
    <geom name="table_leg_fr" class="table" pos="0.35 -0.57 0.34" size="0.025 0.025 0.34"/>
    <geom name="table_leg_bl" class="table" pos="0.89 0.57 0.34" size="0.025 0.025 0.34"/>
    <geom name="table_leg_br" class="table" pos="0.89 -0.57 0.34" size="0.025 0.025 0.34"/>
    <site name="table_top" pos="0.62 0 0.72" size="0.005" rgba="0 0 0 0"/>

    <!-- bin: interior 14 x 14 cm, 5 cm walls; moved by the task through its mocap pose -->
    <body name="bin" mocap="true" pos="0.5 0.28 0.72">
      <geom name="bin_floor" class="bin" pos="0 0 0.005" size="0.08 0.08 0.005"/>
      <geom name="bin_wall_px" class="bin" pos="0.075 0 0.035" size="0.005 0.08 0.025"/>
      <geom name="bin_wall_nx" class="bin" pos="-0.075 0 0.035" size="0.005 0.08 0.025"/>
      <geom name="bin_wall_py" class="bin" pos="0 0.075 0.035" size="0.07 0.005 0.025"/>
      <geom name="bin_wall_ny" class="bin" pos="0 -0.075 0.035" size="0.07 0.005 0.025"/>
      <site name="bin_interior" type="box" pos="0 0 0.04" size="0.07 0.07 0.03" rgba="0 0 0 0"/>
    </body>

    <body name="red_cube" pos="0.5 -0.1 0.7426">
      <freejoint name="red_cube_free"/>
      <geom name="red_cube" class="cube" rgba="0.85 0.1 0.1 1"/>
    </body>
    <body name="green_cube" pos="0.5 0.1 0.7426">
      <freejoint name="green_cube_free"/>
      <geom name="green_cube" class="cube" rgba="0.1 0.75 0.2 1"/>
    </body>

    <camera name="overview" pos="1.6 0 1.6" xyaxes="0 1 0 -0.6 0 0.8" fovy="55"/>
  </worldbody>
</mujoco>
