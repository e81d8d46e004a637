<!--
  Franka Emika Panda arm: kinematic description for gpdmp.

  Provenance: written by the gpdmp project (MIT licence, like the project) from the
  kinematic parameters and limits that Franka Emika publishes in its robot
  documentation ("Robot and interface specifications"):

    * the modified (Craig) Denavit-Hartenberg table, the transform of joint i being
      Rot_x(alpha_{i-1}) Trans_x(a_{i-1}) Rot_z(theta_i) Trans_z(d_i):

        joint   a (m)     d (m)   alpha (rad)
        1       0         0.333   0
        2       0         0       -pi/2
        3       0         0.316   pi/2
        4       0.0825    0       pi/2
        5       -0.0825   0.384   -pi/2
        6       0         0       pi/2
        7       0.088     0       pi/2
        flange  0         0.107   0

      Each body below is one row: pos = (a, -sin(alpha) d, cos(alpha) d), orientation
      Rot_x(alpha), then a hinge about the body's own z axis at its origin.
    * the hand frame: the flange rotated by -pi/4 about its z axis; the point between
      the fingertips (site "tcp") 0.1034 m further along that z axis;
    * the joint position limits (rad) and the joint velocity limits
      (2.1750 rad/s for joints 1-4, 2.6100 rad/s for joints 5-7, stored below as
      <custom><numeric name="velocity_limit:JOINT"/>, which gpdmp.arm reads).

  Link and joint names follow Franka's own descriptions (panda_link0..8, panda_hand,
  panda_joint1..7). The "home" keyframe is the usual "ready" posture of Franka's
  software (0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4).

  Kinematics only. The capsule and box geoms are rough stand-ins for the link shapes
  so that the arm renders plausibly; they are NOT Franka's meshes, and the masses and
  inertias MuJoCo derives from them (density 1000 kg/m^3) are not the real arm's.
  The geoms do not collide (contype/conaffinity 0): a simulator that needs contacts
  should enable them itself. No actuators, no finger joints (the fingers are fixed,
  open).
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <joint type="hinge" axis="0 0 1" limited="true"/>
    <geom type="capsule" contype="0" conaffinity="0" group="1" rgba="0.92 0.92 0.92 1"/>
    <default class="dark">
      <geom rgba="0.25 0.25 0.25 1"/>
    </default>
  </default>

  <custom>
    <numeric name="velocity_limit:panda_joint1" data="2.1750"/>
    <numeric name="velocity_limit:panda_joint2" data="2.1750"/>
    <numeric name="velocity_limit:panda_joint3" data="2.1750"/>
    <numeric name="velocity_limit:panda_joint4" data="2.1750"/>
    <numeric name="velocity_limit:panda_joint5" data="2.6100"/>
    <numeric name="velocity_limit:panda_joint6" data="2.6100"/>
    <numeric name="velocity_limit:panda_joint7" data="2.6100"/>
  </custom>

  <worldbody>
    <body name="panda_link0">
      <geom name="link0_base" type="cylinder" class="dark" size="0.09 0.02" pos="0 0 0.02"/>
      <geom name="link0" size="0.065" fromto="0 0 0.04 0 0 0.14"/>

      <!-- row 1: a = 0, d = 0.333, alpha = 0 -->
      <body name="panda_link1" pos="0 0 0.333">
        <joint name="panda_joint1" range="-2.8973 2.8973"/>
        <geom name="link1" size="0.065" fromto="0 0 -0.18 0 0 -0.04"/>
        <geom name="link1_joint2" size="0.06" fromto="0 -0.06 0 0 0.06 0"/>

        <!-- row 2: a = 0, d = 0, alpha = -pi/2 -->
        <body name="panda_link2" pos="0 0 0" axisangle="1 0 0 -1.5707963267948966">
          <joint name="panda_joint2" range="-1.7628 1.7628"/>
          <geom name="link2" size="0.06" fromto="0 0 0 0 -0.2 0"/>

          <!-- row 3: a = 0, d = 0.316, alpha = pi/2 -->
          <body name="panda_link3" pos="0 -0.316 0" axisangle="1 0 0 1.5707963267948966">
            <joint name="panda_joint3" range="-2.8973 2.8973"/>
            <geom name="link3" size="0.055" fromto="0 0 -0.1 0 0 0"/>
            <geom name="link3_elbow" size="0.055" fromto="0 0 0 0.0825 0 0"/>

            <!-- row 4: a = 0.0825, d = 0, alpha = pi/2 -->
            <body name="panda_link4" pos="0.0825 0 0" axisangle="1 0 0 1.5707963267948966">
              <joint name="panda_joint4" range="-3.0718 -0.0698"/>
              <geom name="link4_elbow" size="0.055" fromto="0 0 -0.055 0 0 0.055"/>
              <geom name="link4" size="0.055" fromto="0 0 0 -0.0825 0.1 0"/>

              <!-- row 5: a = -0.0825, d = 0.384, alpha = -pi/2 -->
              <body name="panda_link5" pos="-0.0825 0.384 0" axisangle="1 0 0 -1.5707963267948966">
                <joint name="panda_joint5" range="-2.8973 2.8973"/>
                <geom name="link5" size="0.05" fromto="0 0 -0.28 0 0 -0.02"/>

                <!-- row 6: a = 0, d = 0, alpha = pi/2 -->
                <body name="panda_link6" pos="0 0 0" axisangle="1 0 0 1.5707963267948966">
                  <joint name="panda_joint6" range="-0.0175 3.7525"/>
                  <geom name="link6" size="0.05" fromto="0 0 -0.05 0 0 0.03"/>
                  <geom name="link6_wrist" size="0.045" fromto="0 0 0 0.088 0 0"/>

                  <!-- row 7: a = 0.088, d = 0, alpha = pi/2 -->
                  <body name="panda_link7" pos="0.088 0 0" axisangle="1 0 0 1.5707963267948966">
                    <joint name="panda_joint7" range="-2.8973 2.8973"/>
                    <geom name="link7" size="0.045" fromto="0 0 -0.04 0 0 0.09"/>

                    <!-- flange: a = 0, d = 0.107, alpha = 0, theta = 0 -->
                    <body name="panda_link8" pos="0 0 0.107">
                      <site name="flange" size="0.005" rgba="1 0 0 1"/>

                      <!-- hand: the flange rotated by -pi/4 about z -->
                      <body name="panda_hand" axisangle="0 0 1 -0.7853981633974483">
                        <geom name="hand" type="box" class="dark" size="0.02 0.095 0.03" pos="0 0 0.03"/>
                        <geom name="finger_left" type="box" class="dark" size="0.01 0.01 0.0225" pos="0 0.03 0.081"/>
                        <geom name="finger_right" type="box" class="dark" size="0.01 0.01 0.0225" pos="0 -0.03 0.081"/>
                        <!-- the point between the fingertips, 0.1034 m along the hand's z -->
                        <site name="tcp" pos="0 0 0.1034" size="0.005" rgba="0 1 0 1"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <keyframe>
    <key name="home" qpos="0 -0.7853981633974483 0 -2.356194490192345 0 1.5707963267948966 0.7853981633974483"/>
  </keyframe>
</mujoco>
