<!--
  KUKA LBR iiwa 7 R800, written from public numbers (see README.md beside this file).
  Units: m, kg, rad, N m. All link frames are parallel to link_0 at q = 0.
  Inertials: CAD-derived set (total 23.90 kg), inertia about the COM in the link frame,
  fullinertia = Ixx Iyy Izz Ixy Ixz Iyz (MuJoCo's order).
  Collision capsules are approximate. The robot's geoms have contype=1 conaffinity=0:
  the robot never collides with itself, but does with scene geoms that have conaffinity=1.
  No rotor inertia (armature), damping or friction: the loader can add armature.
-->
<mujoco model="iiwa7">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81" timestep="0.001"/>

  <default>
    <default class="iiwa">
      <joint type="hinge" limited="true" damping="0" frictionloss="0" armature="0"/>
      <motor gear="1" ctrllimited="true"/>
      <geom type="capsule" contype="1" conaffinity="0" group="3" rgba="1 0.5 0 0.4"/>
      <site size="0.005" rgba="1 0 0 1" group="4"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" rgba="0.9 0.9 0.9 1"/>
      </default>
    </default>
  </default>

  <custom>
    <!-- KUKA data sheet: |qdot| limits in rad/s (98, 98, 100, 130, 140, 180, 180 deg/s);
         MJCF has no velocity-limit attribute, the loader reads this -->
    <numeric name="velocity_limits" data="1.710422666954443 1.710422666954443 1.7453292519943295 2.2689280275926285 2.443460952792061 3.141592653589793 3.141592653589793"/>
  </custom>

  <worldbody>
    <body name="link_0" childclass="iiwa">
      <inertial pos="-0.012857 0 0.069964" mass="4.855658"
                fullinertia="0.017839 0.022294 0.021334 0 0.000781 0"/>
      <geom name="link_0_collision" fromto="0 0 0.03 0 0 0.11" size="0.07"/>
      <geom name="link_0_visual" class="visual" fromto="0 0 0.03 0 0 0.11" size="0.07"/>

      <body name="link_1" pos="0 0 0.1475">
        <inertial pos="0 -0.034819 0.123299" mass="3.394011"
                  fullinertia="0.021383 0.020403 0.007563 0 0 0.003797"/>
        <joint name="A1" axis="0 0 1" range="-2.9670597283903604 2.9670597283903604"/>
        <geom name="link_1_collision" fromto="0 0 0.03 0 0 0.1925" size="0.065"/>
        <geom name="link_1_visual" class="visual" fromto="0 0 0.03 0 0 0.1925" size="0.065"/>

        <body name="link_2" pos="0 0 0.1925">
          <inertial pos="0 0.029293 0.086944" mass="4.031991"
                    fullinertia="0.031697 0.030080 0.009666 0 0 0.005889"/>
          <joint name="A2" axis="0 1 0" range="-2.0943951023931953 2.0943951023931953"/>
          <geom name="link_2_collision" fromto="0 0 0 0 0 0.17" size="0.065"/>
          <geom name="link_2_visual" class="visual" fromto="0 0 0 0 0 0.17" size="0.065"/>

          <body name="link_3" pos="0 0 0.2075">
            <inertial pos="0 0.034819 0.123299" mass="3.394011"
                      fullinertia="0.021383 0.020403 0.007563 0 0 -0.003797"/>
            <joint name="A3" axis="0 0 1" range="-2.9670597283903604 2.9670597283903604"/>
            <geom name="link_3_collision" fromto="0 0 0.03 0 0 0.1925" size="0.06"/>
            <geom name="link_3_visual" class="visual" fromto="0 0 0.03 0 0 0.1925" size="0.06"/>

            <body name="link_4" pos="0 0 0.1925">
              <inertial pos="0 -0.029293 0.086944" mass="4.031989"
                        fullinertia="0.031695 0.030079 0.009665 0 0 -0.005889"/>
              <joint name="A4" axis="0 -1 0" range="-2.0943951023931953 2.0943951023931953"/>
              <geom name="link_4_collision" fromto="0 0 0 0 0 0.17" size="0.06"/>
              <geom name="link_4_visual" class="visual" fromto="0 0 0 0 0 0.17" size="0.06"/>

              <body name="link_5" pos="0 0 0.2075">
                <inertial pos="0 -0.029824 0.076267" mass="1.529239"
                          fullinertia="0.008485 0.007136 0.003848 0 0 0.002806"/>
                <joint name="A5" axis="0 0 1" range="-2.9670597283903604 2.9670597283903604"/>
                <geom name="link_5_collision" fromto="0 0 0.03 0 0 0.17" size="0.06"/>
                <geom name="link_5_visual" class="visual" fromto="0 0 0.03 0 0 0.17" size="0.06"/>

                <body name="link_6" pos="0 0 0.1925">
                  <inertial pos="0 0.000320 0.004950" mass="2.403626"
                            fullinertia="0.007067 0.006804 0.004629 0 0 0.000311"/>
                  <joint name="A6" axis="0 1 0" range="-2.0943951023931953 2.0943951023931953"/>
                  <geom name="link_6_collision" fromto="0 0 -0.01 0 0 0.06" size="0.06"/>
                  <geom name="link_6_visual" class="visual" fromto="0 0 -0.01 0 0 0.06" size="0.06"/>

                  <body name="link_7" pos="0 0 0.091">
                    <inertial pos="0.000003 -0.000002 0.013782" mass="0.259474"
                              fullinertia="0.000171 0.000171 0.000299 0 0 0"/>
                    <joint name="A7" axis="0 0 1" range="-3.0543261909900767 3.0543261909900767"/>
                    <geom name="link_7_collision" fromto="0 0 0 0 0 0.02" size="0.045"/>
                    <geom name="link_7_visual" class="visual" fromto="0 0 0 0 0 0.02" size="0.045"/>
                    <site name="flange" pos="0 0 0.035"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor class="iiwa" name="A1" joint="A1" ctrlrange="-176 176"/>
    <motor class="iiwa" name="A2" joint="A2" ctrlrange="-176 176"/>
    <motor class="iiwa" name="A3" joint="A3" ctrlrange="-110 110"/>
    <motor class="iiwa" name="A4" joint="A4" ctrlrange="-110 110"/>
    <motor class="iiwa" name="A5" joint="A5" ctrlrange="-110 110"/>
    <motor class="iiwa" name="A6" joint="A6" ctrlrange="-40 40"/>
    <motor class="iiwa" name="A7" joint="A7" ctrlrange="-40 40"/>
  </actuator>

  <keyframe>
    <!-- the paper's q(0) = [15.2, 31.9, 50.5, 115.9, -127.3, 49, 0] deg -->
    <key name="home"
         qpos="0.26529004630313807 0.5567600313861911 0.8813912722571364 2.022836603061428 -2.2218041377887814 0.8552113334772214 0.0"/>
  </keyframe>
</mujoco>
