<mujoco model="uav_kinematic">
  <compiler angle="radian" autolimits="true"/>
  <!-- Kinematic quadrotor: three slide joints with stiff velocity servos, gravity compensated.
       Under the implicitfast integrator it tracks a commanded velocity within one physics step.
       Collision geoms: contype 2 / conaffinity 1 (they touch obstacles and ground, not the rover). -->
  <worldbody>
    <body name="base" gravcomp="1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="1.5" diaginertia="0.0347 0.0347 0.0577"/>
      <geom name="hull" type="box" size="0.12 0.12 0.05" rgba="0.15 0.3 0.8 1" contype="2" conaffinity="1" group="1"/>
      <geom name="arm_a" type="capsule" fromto="-0.16 -0.16 0 0.16 0.16 0" size="0.015" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0" group="1"/>
      <geom name="arm_b" type="capsule" fromto="-0.16 0.16 0 0.16 -0.16 0" size="0.015" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0" group="1"/>
      <geom name="rotor_1" type="cylinder" pos="0.16 0.16 0.03" size="0.11 0.005" rgba="0.8 0.8 0.85 0.6" contype="0" conaffinity="0" group="1"/>
      <geom name="rotor_2" type="cylinder" pos="-0.16 0.16 0.03" size="0.11 0.005" rgba="0.8 0.8 0.85 0.6" contype="0" conaffinity="0" group="1"/>
      <geom name="rotor_3" type="cylinder" pos="-0.16 -0.16 0.03" size="0.11 0.005" rgba="0.8 0.8 0.85 0.6" contype="0" conaffinity="0" group="1"/>
      <geom name="rotor_4" type="cylinder" pos="0.16 -0.16 0.03" size="0.11 0.005" rgba="0.8 0.8 0.85 0.6" contype="0" conaffinity="0" group="1"/>
      <site name="center" pos="0 0 0" size="0.02"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="x" kv="3000" ctrlrange="-15 15"/>
    <velocity name="vy" joint="y" kv="3000" ctrlrange="-15 15"/>
    <velocity name="vz" joint="z" kv="3000" ctrlrange="-15 15"/>
  </actuator>
</mujoco>
