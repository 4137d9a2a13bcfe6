<!--
  A small 2-joint, 4-muscle arm in the vertical x-z plane: the package's own test and
  tutorial model for "bring your own MuJoCo model" (ilqg_ld.MujocoDynamics,
  arm_models.MujocoArm(xml=...)). Written for this package.

  Hinge axes along -y, so positive angles flex counter-clockwise in the x-z plane seen
  from -y, and gravity (-z) acts in the plane of motion. Fixed tendons with constant
  moment arms (4 cm shoulder, 3 cm elbow); MuJoCo <muscle> actuators with the default
  activation dynamics and a non-zero lower control bound (ctrlrange 0.01..1). No
  contacts (geoms are visual). Timestep 2 ms (5 substeps per 10 ms control step).
-->
<mujoco model="ilqg_ld_toy_arm">
  <compiler angle="degree" inertiafromgeom="false"/>
  <option timestep="0.002" integrator="Euler" gravity="0 0 -9.81"/>
  <default>
    <joint type="hinge" axis="0 -1 0" limited="true" damping="0.2"/>
    <geom contype="0" conaffinity="0" rgba="0.7 0.7 0.8 1"/>
    <muscle ctrllimited="true" ctrlrange="0.01 1" timeconst="0.01 0.04"/>
  </default>
  <worldbody>
    <body name="upper" pos="0 0 0">
      <joint name="shoulder" range="-60 120"/>
      <inertial pos="0.15 0 0" mass="1.5" diaginertia="0.002 0.012 0.012"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
      <body name="lower" pos="0.3 0 0">
        <joint name="elbow" range="0 150"/>
        <inertial pos="0.15 0 0" mass="1.2" diaginertia="0.0015 0.009 0.009"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.015"/>
        <site name="hand" pos="0.3 0 0" size="0.01"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="SF"><joint joint="shoulder" coef="-0.04"/></fixed>
    <fixed name="SE"><joint joint="shoulder" coef="0.04"/></fixed>
    <fixed name="EF"><joint joint="elbow" coef="-0.03"/></fixed>
    <fixed name="EE"><joint joint="elbow" coef="0.03"/></fixed>
  </tendon>
  <actuator>
    <muscle name="SF" tendon="SF" force="500" lengthrange="-0.0837758 0.0418879"/>
    <muscle name="SE" tendon="SE" force="500" lengthrange="-0.0418879 0.0837758"/>
    <muscle name="EF" tendon="EF" force="300" lengthrange="-0.0785398 0"/>
    <muscle name="EE" tendon="EE" force="300" lengthrange="0 0.0785398"/>
  </actuator>
</mujoco>
