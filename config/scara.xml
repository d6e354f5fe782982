<!--
  The paper's SCARA arm (Hyun et al. 1988, Table 1) for MuJoCo: the same arm
  as pointwise's closed-form model (src/model/scara.rs) and config/paper.toml.

  Two revolute joints about vertical axes (z), so gravity does not load them.
  Links are uniform rods along their body's x axis: mass m, length l, centre
  of mass at l/2, moment of inertia m l^2 / 12 about the centre (about the
  y and z axes; a thin rod has none about its own axis, x). The payload is a
  point mass at the tip of link 2: a welded body with no rotational inertia.
  No damping, armature, friction, joint limits or contacts. RK4 at the plant
  step 0.1 ms; torques enter as motors with gear 1 and no control range.

  m1 = 2.7 kg, l1 = 0.4 m: I1 = 2.7 * 0.16 / 12   = 0.036 kg m^2
  m2 = 1.7 kg, l2 = 0.3 m: I2 = 1.7 * 0.09 / 12   = 0.01275 kg m^2
  mt = 0.6 kg at (l2, 0, 0) of link 2.

  examples/mujoco-plant/plant.py checks these values against the [arm]
  section of the config it runs and refuses a mismatch.
-->
<mujoco model="pointwise-scara">
  <compiler angle="radian" inertiafromgeom="false" balanceinertia="false"/>
  <option timestep="0.0001" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable" energy="enable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 0 1" limited="false" damping="0" armature="0" frictionloss="0"/>
    <geom contype="0" conaffinity="0" mass="0"/>
  </default>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="joint1"/>
      <inertial pos="0.2 0 0" mass="2.7" diaginertia="1e-9 0.036 0.036"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.015"/>
      <body name="link2" pos="0.4 0 0">
        <joint name="joint2"/>
        <inertial pos="0.15 0 0" mass="1.7" diaginertia="1e-9 0.01275 0.01275"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.012"/>
        <body name="tip" pos="0.3 0 0">
          <inertial pos="0 0 0" mass="0.6" diaginertia="0 0 0"/>
          <geom type="sphere" size="0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="tau1" joint="joint1" gear="1" ctrllimited="false"/>
    <motor name="tau2" joint="joint2" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
