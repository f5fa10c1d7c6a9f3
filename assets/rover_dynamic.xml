<mujoco model="rover_dynamic">
  <compiler angle="radian" autolimits="true"/>
  <!-- Dynamic differential-drive rover: a 20 kg free chassis (0.5 m x 0.32 m) on two driven
       wheels at its centre (contact spheres of radius 0.1 m drawn as tyres, track 0.4 m, velocity
       servos limited to 6 N m, below the traction limit) and two ball casters, front and rear, on
       sprung, damped slides that stop the chassis rocking without taking the wheels' load.
       The body origin is the axle midpoint; the reference site "center" lies below it on the
       ground. Every part of the rover is within 0.33 m of it. mjlos.vehicles.DiffDriveOnboard
       steers a point a little ahead of it (feedback linearisation). -->
  <default>
    <default class="wheel">
      <joint type="hinge" axis="0 1 0" damping="0.05"/>
      <geom type="sphere" size="0.1" friction="1.2 0.01 0.001" contype="2" conaffinity="1" group="4" mass="1.0"/>
    </default>
    <default class="tyre">
      <geom type="cylinder" euler="1.5708 0 0" size="0.1 0.03" rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0" group="1" mass="0"/>
    </default>
    <default class="caster">
      <joint type="slide" axis="0 0 1" stiffness="1500" damping="150" range="-0.03 0.03"/>
      <geom type="sphere" size="0.04" friction="0 0 0" contype="2" conaffinity="1" group="1" mass="0.2" rgba="0.3 0.3 0.3 1"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <freejoint name="free"/>
      <inertial pos="0 0 0.04" mass="20" diaginertia="0.25 0.45 0.6"/>
      <geom name="chassis" type="box" pos="0 0 0.12" size="0.25 0.16 0.07" rgba="0.9 0.55 0.1 1" contype="2" conaffinity="1" group="1" mass="0"/>
      <geom name="mast" type="cylinder" pos="-0.15 0 0.34" size="0.015 0.15" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0" group="1" mass="0"/>
      <site name="center" pos="0 0 -0.1" size="0.03"/>
      <body name="caster_front" pos="0.2 0 -0.06"><joint name="caster_front" class="caster"/><geom name="caster_front" class="caster"/></body>
      <body name="caster_rear" pos="-0.2 0 -0.06"><joint name="caster_rear" class="caster"/><geom name="caster_rear" class="caster"/></body>
      <body name="wheel_l" pos="0 0.2 0"><joint name="wheel_l" class="wheel"/><geom name="wheel_l" class="wheel"/><geom name="tyre_l" class="tyre"/></body>
      <body name="wheel_r" pos="0 -0.2 0"><joint name="wheel_r" class="wheel"/><geom name="wheel_r" class="wheel"/><geom name="tyre_r" class="tyre"/></body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="wheel_l" joint="wheel_l" kv="20" forcerange="-6 6" ctrlrange="-80 80"/>
    <velocity name="wheel_r" joint="wheel_r" kv="20" forcerange="-6 6" ctrlrange="-80 80"/>
  </actuator>
</mujoco>
