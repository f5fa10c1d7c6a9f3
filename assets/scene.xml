<mujoco model="mjlos_scene">
  <!-- Shared scene: physics options, visual settings and materials. mjlos.mjcf sizes the ground
       to the world's bounds and adds the obstacles, the vehicles and the cameras. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.02" integrator="implicitfast" gravity="0 0 -9.81" impratio="10" cone="elliptic"/>
  <visual>
    <global offwidth="1280" offheight="720" azimuth="225" elevation="-35"/>
    <quality shadowsize="4096"/>
    <map znear="0.05" zfar="800" haze="0.2"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.1 0.15 0.25" width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.36 0.30" rgb2="0.28 0.32 0.26" width="512" height="512" mark="edge" markrgb="0.4 0.44 0.38"/>
    <material name="ground" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
    <material name="obstacle" rgba="0.62 0.60 0.56 1"/>
    <material name="elevated" rgba="0.75 0.45 0.35 1"/>
    <material name="occluder" rgba="0.70 0.22 0.18 1"/>
    <material name="goal_uav" rgba="0.2 0.5 1.0 0.5"/>
    <material name="goal_ugv" rgba="1.0 0.6 0.1 0.5"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 200" dir="-0.4 -0.3 -1" diffuse="0.7 0.7 0.7" castshadow="true"/>
  </worldbody>
</mujoco>
