<mujoco model="rover_kinematic">
  <compiler angle="radian" autolimits="true"/>
  <!-- Kinematic rover: planar slides and yaw with stiff velocity servos; the chassis clears the
       ground, so it touches only obstacles. -->
  <worldbody>
    <body name="base">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0.25" mass="20" diaginertia="0.4 0.7 0.9"/>
      <geom name="chassis" type="box" pos="0 0 0.25" size="0.3 0.2 0.1" rgba="0.9 0.55 0.1 1" contype="2" conaffinity="1" group="1"/>
      <geom name="mast" type="cylinder" pos="-0.15 0 0.5" size="0.015 0.15" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0" group="1"/>
      <geom name="wheel_l" type="cylinder" pos="0.05 0.24 0.12" euler="1.5708 0 0" size="0.12 0.03" rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0" group="1"/>
      <geom name="wheel_r" type="cylinder" pos="0.05 -0.24 0.12" euler="1.5708 0 0" size="0.12 0.03" rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0" group="1"/>
      <site name="center" pos="0 0 0" size="0.02"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="x" kv="40000" ctrlrange="-10 10"/>
    <velocity name="vy" joint="y" kv="40000" ctrlrange="-10 10"/>
    <velocity name="wz" joint="yaw" kv="2000" ctrlrange="-6 6"/>
  </actuator>
</mujoco>
