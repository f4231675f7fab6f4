<!--
  mjhop: the planar human-like hopping leg of the paper (Sec. 2.1, Fig. 1).

  Generalized coordinates, in this qpos order (eq. 1 ff.):
    q = [x_A, z_A, th1, th12, th23, th_r]
  slide x and slide z of the tiptoe A, the foot angle th1 at A (from the horizontal),
  the relative ankle angle th12 (B), the relative knee angle th23 (C) and the reaction-wheel
  angle th_r relative to the thigh (D). Hinge axes point along -y, so that every angle is
  counter-clockwise positive when the x-z plane is drawn with x to the right and z up.

  Each segment is a homogeneous rod: its mass sits at mid-segment with inertia m l^2 / 12 about
  the hinge axis (the explicit <inertial> elements; geoms carry no mass). The upper body is a
  point mass m_r at D plus the wheel inertia J_r about D. With these, MuJoCo's mass matrix is the
  paper's H(q) exactly (tests/test_reference_dynamics.py checks it against the reference model).

  The torsional springs k_B (theta_12 - alpha_12) and k_C (theta_23 - alpha_23) are joint
  stiffness with springref. The only contact is the tiptoe sphere, centred on A, against a floor
  lowered by the sphere radius so that z_A = 0 at touchdown (eq. 4). Contact settings emulate the
  perfectly inelastic, no-slip impact (see the README, "The model": direct solref stiffness/damping,
  elliptic cone, impratio, dt = 1e-4).
-->
<mujoco model="mjhop_hopper">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="1e-4" integrator="Euler" cone="elliptic" impratio="10" gravity="0 0 -9.81">
    <flag energy="enable"/>
  </option>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.85 0.88" rgb2="0.72 0.75 0.78"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.05"/>
    <material name="foot" rgba="0.85 0.33 0.25 1"/>
    <material name="shank" rgba="0.25 0.45 0.8 1"/>
    <material name="thigh" rgba="0.2 0.65 0.45 1"/>
    <material name="wheel" rgba="0.55 0.55 0.6 1"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <joint limited="false" damping="0" armature="0" frictionloss="0"/>
  </default>

  <worldbody>
    <light name="sun" pos="0 -2 4" dir="0 0.5 -1" directional="true"/>
    <!-- Floor at minus the tiptoe radius: z_A = 0 when the sphere touches it. -->
    <geom name="floor" type="plane" pos="0 0 -0.001" size="0 0 0.05" material="grid" group="0"/>

    <!-- Segment 1: the foot, from the tiptoe A to the ankle B. -->
    <body name="foot" pos="0 0 0">
      <joint name="x_A" type="slide" axis="1 0 0"/>
      <joint name="z_A" type="slide" axis="0 0 1"/>
      <joint name="th1" type="hinge" axis="0 -1 0"/>
      <inertial pos="0.1 0 0" mass="1.0" diaginertia="1e-7 0.003333333333333333 0.003333333333333333"/>
      <geom name="tiptoe" type="sphere" size="0.001" pos="0 0 0" group="0"/>
      <geom name="foot" type="capsule" fromto="0 0 0 0.2 0 0" size="0.012" material="foot"/>
      <site name="A" pos="0 0 0" size="0.005"/>
      <!-- trackcom keeps the offset from the CoM at qpos0 (x_G = 0.994 m there): centred on G. -->
      <camera name="track" mode="trackcom" pos="0.994 -3.2 -0.4" xyaxes="1 0 0 0 0 1"/>

      <!-- Segment 2: the shank, from the ankle B to the knee C. -->
      <body name="shank" pos="0.2 0 0">
        <joint name="th12" type="hinge" axis="0 -1 0" stiffness="600" springref="-1.0471975511965976"/>
        <inertial pos="0.215 0 0" mass="3.3" diaginertia="1e-7 0.0508475 0.0508475"/>
        <geom name="shank" type="capsule" fromto="0 0 0 0.43 0 0" size="0.02" material="shank"/>
        <site name="B" pos="0 0 0" size="0.005"/>

        <!-- Segment 3: the thigh, from the knee C to the hip D. -->
        <body name="thigh" pos="0.43 0 0">
          <joint name="th23" type="hinge" axis="0 -1 0" stiffness="1500" springref="0.4363323129985824"/>
          <inertial pos="0.215 0 0" mass="7.0" diaginertia="1e-7 0.10785833333333333 0.10785833333333333"/>
          <geom name="thigh" type="capsule" fromto="0 0 0 0.43 0 0" size="0.025" material="thigh"/>
          <site name="C" pos="0 0 0" size="0.005"/>

          <!-- The upper body: a reaction wheel of mass m_r at the hip D, inertia J_r about D. -->
          <body name="wheel" pos="0.43 0 0">
            <joint name="th_r" type="hinge" axis="0 -1 0"/>
            <inertial pos="0 0 0" mass="58.7" diaginertia="2.5 5.0 2.5"/>
            <geom name="wheel" type="cylinder" fromto="0 -0.03 0 0 0.03 0" size="0.15" material="wheel"/>
            <geom name="wheel_mark" type="box" pos="0.1 0 0" size="0.05 0.035 0.01" rgba="0.2 0.2 0.2 1"/>
            <site name="D" pos="0 0 0" size="0.005"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- The only contact: tiptoe sphere on the floor. Direct (negative) solref: stiffness 1e6 N/m
         per unit mass-scaled constraint, damping 1e4, heavily overdamped: no rebound. -->
    <pair name="tiptoe_floor" geom1="tiptoe" geom2="floor" condim="3"
          friction="1.5 1.5 0.005 0.0001 0.0001" solref="-1e6 -1e4" margin="0"/>
  </contact>

  <!-- Torque limits of the motors (N m): a third above the largest torques on the orbits of the
       supported speed range (|M_B| = |M_C| <= 376, |M_D| <= 277), so that they never bind on
       the gait; off it they keep the energy law (15)-(16) of a collapsing hopper physical.
       mjhop's Simulator(torque_limits=False) removes them (the paper's unbounded motors). -->
  <actuator>
    <motor name="M_B" joint="th12" gear="1" ctrlrange="-500 500"/>
    <motor name="M_C" joint="th23" gear="1" ctrlrange="-500 500"/>
    <motor name="M_D" joint="th_r" gear="1" ctrlrange="-400 400"/>
  </actuator>

  <!-- The standing drop, where every run from rest starts (mjhop.params.standing_drop): at rest,
       z_A = 0.05 m, th1 = 129 deg, the springs unstretched (th12, th23 at their springref),
       th_r = 0, and x_A such that x_G = 0 (tests/test_params.py checks these). -->
  <keyframe>
    <key name="standing_drop"
         qpos="0.003353501136377652 0.05 2.251474735072685 -1.0471975511965976 0.4363323129985824 0"/>
  </keyframe>
</mujoco>
