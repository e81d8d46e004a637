<!--
  The generic 6-joint test arm of tests/data/arm6.urdf written as MJCF (gpdmp's tests;
  not a real robot; MIT). Same bodies, joints, limits and tip; body orientations use
  the URDF's rpy convention (extrinsic x-y-z, eulerseq="XYZ"). The continuous joint
  (joint6) has no range. Velocity limits as <custom><numeric name="velocity_limit:..."/>.
-->
<mujoco model="arm6">
  <compiler angle="radian" eulerseq="XYZ" autolimits="true"/>
  <default>
    <geom type="capsule" size="0.03" contype="0" conaffinity="0"/>
  </default>
  <custom>
    <numeric name="velocity_limit:joint1" data="2.0"/>
    <numeric name="velocity_limit:joint2" data="2.0"/>
    <numeric name="velocity_limit:joint3" data="2.5"/>
    <numeric name="velocity_limit:joint4" data="3.0"/>
    <numeric name="velocity_limit:joint5" data="3.0"/>
    <numeric name="velocity_limit:joint6" data="4.0"/>
  </custom>
  <worldbody>
    <body name="base_link">
      <geom type="cylinder" size="0.08 0.05"/>
      <body name="link1" pos="0 0 0.15">
        <joint name="joint1" type="hinge" axis="0 0 1" range="-2.9 2.9"/>
        <geom fromto="0 0 0 0 0 0.1"/>
        <body name="camera_link" pos="0.05 0 0.05"/>
        <body name="link2" pos="0 0.05 0.1">
          <joint name="joint2" type="hinge" axis="0 1 0" range="-1.9 1.9"/>
          <geom fromto="0 0 0 0 -0.02 0.35"/>
          <body name="link3" pos="0 -0.02 0.35">
            <joint name="joint3" type="hinge" axis="0 1 0" range="-2.5 2.5"/>
            <geom fromto="0 0 0 0.3 0 0.03"/>
            <body name="link4" pos="0.3 0 0.03" euler="0 1.5707963267948966 0">
              <joint name="joint4" type="hinge" axis="0 0 1" range="-3.0 3.0"/>
              <geom fromto="0 0 0 0 0 0.05"/>
              <body name="link5" pos="0 0 0.05" euler="0 -1.5707963267948966 0">
                <joint name="joint5" type="hinge" axis="0 1 0" range="-2.0 2.0"/>
                <geom fromto="0 0 0 0.08 0 0"/>
                <body name="link6" pos="0.08 0 0">
                  <joint name="joint6" type="hinge" axis="1 0 0"/>
                  <geom fromto="0 0 0 0.06 0 0.01" size="0.02"/>
                  <body name="tool0" pos="0.06 0 0.01" euler="0.1 0.2 0.3">
                    <site name="tcp" size="0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
