<!--
  quadadapt quadrotor: the vehicle of the paper's Table 1 (see README.md in this folder for the
  source of every number). Body frame: x forward, y left, z up; X configuration.

  quadadapt.vehicle.build_model() loads this file through MjSpec and writes the parameters of a
  scenario into it (mass, inertia, CoM, arm length, yaw coefficient, rotor mode); the numbers below
  are the nominal ones, and a test checks that both agree.
-->
<mujoco model="quadadapt_quadrotor">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0001" integrator="RK4" gravity="0 0 -9.8"/>

  <default>
    <default class="quadrotor">
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" mass="0" density="0"/>
        <default class="arm">
          <geom type="capsule" size="0.007" rgba="0.2 0.2 0.22 1"/>
        </default>
        <default class="rotor_disc">
          <geom type="cylinder" size="0.065 0.002" rgba="0.6 0.75 0.9 0.5"/>
        </default>
        <default class="motor">
          <geom type="cylinder" size="0.012 0.012" rgba="0.15 0.15 0.15 1"/>
        </default>
      </default>
      <site group="5" size="0.005"/>
      <!-- Rotor i: thrust f_i along body z at its site, reaction torque c*f_i about body z. -->
      <default class="rotor">
        <general ctrlrange="0 3.185" dyntype="filterexact" dynprm="0.02" gainprm="1" biastype="none"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Reference frame for the world-frame drag actuators: the world origin. -->
    <site name="world_origin" pos="0 0 0" group="5"/>
    <body name="quadrotor" pos="0 0 1" childclass="quadrotor">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.52" diaginertia="0.0069 0.0069 0.0129"/>
      <geom name="hub" class="visual" type="box" size="0.045 0.03 0.015" rgba="0.85 0.35 0.1 1"/>
      <geom name="arm1" class="arm" fromto="0 0 0 -0.14495689014324226 0.14495689014324226 0"/>
      <geom name="arm2" class="arm" fromto="0 0 0 -0.14495689014324226 -0.14495689014324226 0"/>
      <geom name="arm3" class="arm" fromto="0 0 0 0.14495689014324226 -0.14495689014324226 0"/>
      <geom name="arm4" class="arm" fromto="0 0 0 0.14495689014324226 0.14495689014324226 0"/>
      <geom name="motor1" class="motor" pos="-0.14495689014324226 0.14495689014324226 0.006"/>
      <geom name="motor2" class="motor" pos="-0.14495689014324226 -0.14495689014324226 0.006"/>
      <geom name="motor3" class="motor" pos="0.14495689014324226 -0.14495689014324226 0.006"/>
      <geom name="motor4" class="motor" pos="0.14495689014324226 0.14495689014324226 0.006"/>
      <geom name="rotor1_disc" class="rotor_disc" pos="-0.14495689014324226 0.14495689014324226 0.02"/>
      <geom name="rotor2_disc" class="rotor_disc" pos="-0.14495689014324226 -0.14495689014324226 0.02"/>
      <geom name="rotor3_disc" class="rotor_disc" pos="0.14495689014324226 -0.14495689014324226 0.02"/>
      <geom name="rotor4_disc" class="rotor_disc" pos="0.14495689014324226 0.14495689014324226 0.02"/>
      <site name="rotor1" pos="-0.14495689014324226 0.14495689014324226 0"/>
      <site name="rotor2" pos="-0.14495689014324226 -0.14495689014324226 0"/>
      <site name="rotor3" pos="0.14495689014324226 -0.14495689014324226 0"/>
      <site name="rotor4" pos="0.14495689014324226 0.14495689014324226 0"/>
      <site name="imu" pos="0 0 0"/>
      <!-- Point where translational drag acts: kept on the centre of mass by the builder. -->
      <site name="com" pos="0 0 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- gear = (0 0 1 0 0 +-c), c = d/b: rotors 1 and 3 spin one way, 2 and 4 the other. -->
    <general name="rotor1" class="rotor" site="rotor1" gear="0 0 1 0 0 0.023961661341853034"/>
    <general name="rotor2" class="rotor" site="rotor2" gear="0 0 1 0 0 -0.023961661341853034"/>
    <general name="rotor3" class="rotor" site="rotor3" gear="0 0 1 0 0 0.023961661341853034"/>
    <general name="rotor4" class="rotor" site="rotor4" gear="0 0 1 0 0 -0.023961661341853034"/>
    <!-- Eq. (1) drag, -kt*v in the world frame at the CoM: a linear damper on the velocity of the
         com site relative to the world origin, one per world axis, integrated inside mj_step. -->
    <general name="drag_x" site="com" refsite="world_origin" gear="1 0 0 0 0 0"
             gainprm="0" biastype="affine" biasprm="0 0 -0.95"/>
    <general name="drag_y" site="com" refsite="world_origin" gear="0 1 0 0 0 0"
             gainprm="0" biastype="affine" biasprm="0 0 -0.95"/>
    <general name="drag_z" site="com" refsite="world_origin" gear="0 0 1 0 0 0"
             gainprm="0" biastype="affine" biasprm="0 0 -0.95"/>
  </actuator>

  <sensor>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accel" site="imu"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- Hover: the four thrusts sum to m*g = 0.52 kg * 9.8 m/s^2 = 5.096 N. -->
    <key name="hover" qpos="0 0 1 1 0 0 0" ctrl="1.274 1.274 1.274 1.274 0 0 0" act="1.274 1.274 1.274 1.274"/>
  </keyframe>
</mujoco>
