<mujoco model="uav_dynamic">
  <compiler angle="radian" autolimits="true"/>
  <!-- Dynamic quadrotor (X configuration, 450 mm class): a free body of 1.5 kg, four rotors as
       thrust actuators on their sites with a first-order motor lag (20 ms), 0-8 N each
       (thrust-to-weight 2.2), rotor drag torque 0.016 m x thrust with alternating sign.
       mjlos.vehicles.QuadrotorOnboard turns velocity commands into rotor thrusts. -->
  <worldbody>
    <body name="base">
      <freejoint name="free"/>
      <inertial pos="0 0 0" mass="1.5" diaginertia="0.0347 0.0347 0.0577"/>
      <geom name="hull" type="box" size="0.12 0.12 0.05" rgba="0.15 0.3 0.8 1" contype="2" conaffinity="1" group="1" mass="0"/>
      <geom name="arm_a" type="capsule" fromto="-0.16 -0.16 0 0.16 0.16 0" size="0.015" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0" group="1" mass="0"/>
      <geom name="arm_b" type="capsule" fromto="-0.16 0.16 0 0.16 -0.16 0" size="0.015" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0" group="1" mass="0"/>
      <geom name="rotor_1" type="cylinder" pos="0.16 0.16 0.03" size="0.11 0.005" rgba="0.8 0.8 0.85 0.6" contype="0" conaffinity="0" group="1" mass="0"/>
      <geom name="rotor_2" type="cylinder" pos="-0.16 0.16 0.03" size="0.11 0.005" rgba="0.8 0.8 0.85 0.6" contype="0" conaffinity="0" group="1" mass="0"/>
      <geom name="rotor_3" type="cylinder" pos="-0.16 -0.16 0.03" size="0.11 0.005" rgba="0.8 0.8 0.85 0.6" contype="0" conaffinity="0" group="1" mass="0"/>
      <geom name="rotor_4" type="cylinder" pos="0.16 -0.16 0.03" size="0.11 0.005" rgba="0.8 0.8 0.85 0.6" contype="0" conaffinity="0" group="1" mass="0"/>
      <site name="center" pos="0 0 0" size="0.02"/>
      <site name="rotor_1" pos="0.16 0.16 0.03" size="0.01"/>
      <site name="rotor_2" pos="-0.16 0.16 0.03" size="0.01"/>
      <site name="rotor_3" pos="-0.16 -0.16 0.03" size="0.01"/>
      <site name="rotor_4" pos="0.16 -0.16 0.03" size="0.01"/>
    </body>
  </worldbody>
  <actuator>
    <general name="thrust_1" site="rotor_1" gear="0 0 1 0 0 -0.016" ctrlrange="0 8" dyntype="filter" dynprm="0.02"/>
    <general name="thrust_2" site="rotor_2" gear="0 0 1 0 0 0.016" ctrlrange="0 8" dyntype="filter" dynprm="0.02"/>
    <general name="thrust_3" site="rotor_3" gear="0 0 1 0 0 -0.016" ctrlrange="0 8" dyntype="filter" dynprm="0.02"/>
    <general name="thrust_4" site="rotor_4" gear="0 0 1 0 0 0.016" ctrlrange="0 8" dyntype="filter" dynprm="0.02"/>
  </actuator>
  <sensor>
    <gyro name="gyro" site="center"/>
  </sensor>
</mujoco>
