<!--
  diffbot: a differential-drive research vehicle for mjnav (robot only; scene.xml adds floor and
  light). Provenance of every figure is in README.md beside this file.

  Frames: the base frame sits at the midpoint of the wheel axle, x forward, z up; on the floor it
  is wheel_radius = 0.075 m above the ground. The pose (x, y, theta) mjnav reports is this frame.
  Geom groups (MuJoCo Menagerie convention): 2 = visual only, 3 = collision. Collision bits:
  contype/conaffinity bit 0 (1) = touches the floor (wheels, caster); bit 1 (2) = footprint that
  touches obstacles and walls (the chassis). Nothing else of the robot collides.
-->
<mujoco model="diffbot">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <default class="diffbot">
      <joint damping="0.005" armature="0.002"/>
      <motor ctrlrange="-1.2 1.2"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" density="0"/>
        <default class="wheel">
          <!-- a sphere touches the floor at one point: no yaw drift (field notes) -->
          <geom type="sphere" size="0.075" contype="1" conaffinity="1" condim="3"
                friction="1.0"/>
        </default>
        <default class="caster">
          <!-- ball transfer unit: frictionless, wins the friction mix (model/car in MuJoCo) -->
          <geom type="sphere" size="0.025" contype="1" conaffinity="1" condim="1" priority="1"
                friction="0 0 0"/>
        </default>
        <default class="footprint">
          <geom type="cylinder" size="0.25 0.06" contype="2" conaffinity="0" condim="3"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="body_paint" rgba="0.15 0.35 0.7 1"/>
    <material name="rubber" rgba="0.08 0.08 0.08 1"/>
    <material name="hub" rgba="0.7 0.7 0.72 1"/>
    <material name="sensor_black" rgba="0.1 0.1 0.1 1"/>
    <material name="footprint_ghost" rgba="0.9 0.2 0.2 0.25"/>
  </asset>

  <worldbody>
    <body name="base" pos="0 0 0.075" childclass="diffbot">
      <freejoint name="root"/>
      <!-- 7.0 kg chassis + battery, solid-cylinder inertia (README), CoM 0.07 m behind the axle
           so the rear caster carries ~1/3 of the weight and hard braking cannot tip the robot -->
      <inertial pos="-0.07 0 0.02" mass="7.0" diaginertia="0.0931 0.0931 0.1694"/>
      <geom name="footprint" class="footprint" pos="0 0 0.05" material="footprint_ghost"/>
      <geom name="deck" class="visual" type="box" size="0.2 0.16 0.04" pos="-0.02 0 0.03"
            material="body_paint"/>
      <geom name="top_plate" class="visual" type="cylinder" size="0.25 0.01" pos="0 0 0.1"
            material="body_paint"/>
      <geom name="bumper" class="visual" type="box" size="0.02 0.12 0.03" pos="0.22 0 0.04"
            material="sensor_black"/>
      <geom name="lidar_housing" class="visual" type="cylinder" size="0.035 0.02"
            pos="0.1 0 0.13" material="sensor_black"/>
      <geom name="caster_mount" class="visual" type="cylinder" size="0.03 0.015"
            pos="-0.2 0 -0.01" material="hub"/>
      <geom name="caster" class="caster" pos="-0.2 0 -0.05" material="hub"/>
      <site name="lidar" pos="0.1 0 0.16" size="0.01" group="2"/>
      <site name="imu" pos="0 0 0.02" size="0.01" group="2"/>
      <camera name="chase" pos="-0.9 0 0.7" xyaxes="0 -1 0 0.616 0 0.788" fovy="60"/>

      <body name="left_wheel" pos="0 0.2 0">
        <inertial pos="0 0 0" mass="0.4" diaginertia="0.000616 0.001125 0.000616"/>
        <joint name="left_wheel" type="hinge" axis="0 1 0"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_tyre" class="visual" type="cylinder" size="0.075 0.02"
              zaxis="0 1 0" material="rubber"/>
        <geom name="left_hub" class="visual" type="cylinder" size="0.03 0.021"
              zaxis="0 1 0" material="hub"/>
      </body>
      <body name="right_wheel" pos="0 -0.2 0">
        <inertial pos="0 0 0" mass="0.4" diaginertia="0.000616 0.001125 0.000616"/>
        <joint name="right_wheel" type="hinge" axis="0 1 0"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_tyre" class="visual" type="cylinder" size="0.075 0.02"
              zaxis="0 1 0" material="rubber"/>
        <geom name="right_hub" class="visual" type="cylinder" size="0.03 0.021"
              zaxis="0 1 0" material="hub"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- wheel torque [N m] after the gearbox; the firmware's PI loop sets it at 50 Hz -->
    <motor name="left_motor" class="diffbot" joint="left_wheel" gear="1"/>
    <motor name="right_motor" class="diffbot" joint="right_wheel" gear="1"/>
  </actuator>

  <sensor>
    <jointpos name="left_encoder" joint="left_wheel"/>
    <jointpos name="right_encoder" joint="right_wheel"/>
    <gyro name="gyro" site="imu"/>
  </sensor>

  <keyframe>
    <!-- resting on the floor at the origin, facing +x, wheels at zero -->
    <key name="home" qpos="0 0 0.075 1 0 0 0 0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
