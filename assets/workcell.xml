<!--
  teleservo workcell: a ROTEX-like cell of 80 x 50 x 110 cm (x, y, z), world z up, floor at z = 0.

  Everything that moves with the kinematics lives under the single root body "cell" at the identity
  pose: pinocchio's MJCF parser reads only the first body under <worldbody> and drops its pose, so an
  identity root keeps both parsers in agreement (sim/kinematics.py still re-applies it, and the tests
  compare against mj_jacSite). The disk is the one free body; it is held by one of two welds (gripper
  or stowage rack), chosen per scenario.

  The pan-tilt heads aim their cameras at the workspace centre (0, -0.03, 0.2) at pan = tilt = 0.
  Colours are matte, lights cast no shadows: trackable contrast edges and fast CPU rendering.
-->
<mujoco model="teleservo_workcell">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" noslip_iterations="3"/>

  <visual>
    <global offwidth="1280" offheight="960" azimuth="120" elevation="-25"/>
    <quality shadowsize="0" offsamples="4"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>

  <default>
    <geom contype="1" conaffinity="1" condim="3" friction="0.8 0.02 0.001" material="steel"/>
    <joint damping="0.5" armature="0.01"/>
    <default class="target">
      <geom type="box" contype="0" conaffinity="0"/>
    </default>
    <default class="marking">
      <geom type="box" contype="0" conaffinity="0" material="marking"/>
    </default>
    <default class="arm">
      <!-- no passive damping: the velocity servo is the damping, and any extra biases the speed -->
      <joint damping="0" armature="0.05"/>
      <!-- kv high enough that coupling torques barely disturb a commanded joint speed -->
      <velocity kv="120" forcerange="-150 150"/>
      <default class="wrist">
        <!-- the wrist's inertia is small: a softer servo and torque limit keep a saturated step stable -->
        <velocity kv="20" forcerange="-30 30"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="room" rgba="0.55 0.56 0.58 1" specular="0" shininess="0" reflectance="0"/>
    <material name="floor" rgba="0.42 0.45 0.5 1" specular="0" shininess="0" reflectance="0"/>
    <material name="frame" rgba="0.6 0.61 0.63 1" specular="0" shininess="0" reflectance="0"/>
    <material name="panel" rgba="0.62 0.64 0.67 1" specular="0" shininess="0" reflectance="0"/>
    <material name="steel" rgba="0.7 0.72 0.75 1" specular="0" shininess="0" reflectance="0"/>
    <material name="arm" rgba="0.86 0.86 0.84 1" specular="0" shininess="0" reflectance="0"/>
    <material name="joint" rgba="0.25 0.3 0.4 1" specular="0" shininess="0" reflectance="0"/>
    <material name="palm" rgba="0.18 0.18 0.2 1" specular="0" shininess="0" reflectance="0"/>
    <material name="finger" rgba="0.78 0.8 0.82 1" specular="0" shininess="0" reflectance="0"/>
    <material name="lens" rgba="0.05 0.05 0.06 1" specular="0" shininess="0" reflectance="0"/>
    <material name="drive" rgba="0.86 0.83 0.74 1" specular="0" shininess="0" reflectance="0"/>
    <material name="drive_side" rgba="0.42 0.45 0.5 1" specular="0" shininess="0" reflectance="0"/>
    <material name="slot" rgba="0.04 0.04 0.05 1" specular="0" shininess="0" reflectance="0"/>
    <material name="disk" rgba="0.06 0.06 0.07 1" specular="0" shininess="0" reflectance="0"/>
    <material name="shutter" rgba="0.75 0.76 0.78 1" specular="0" shininess="0" reflectance="0"/>
    <material name="label" rgba="0.95 0.95 0.92 1" specular="0" shininess="0" reflectance="0"/>
    <material name="oru" rgba="0.85 0.62 0.2 1" specular="0" shininess="0" reflectance="0"/>
    <material name="handle" rgba="0.3 0.32 0.35 1" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_0" type="2d" file="textures/target_0.png"/>
    <material name="target_0" texture="target_0" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_1" type="2d" file="textures/target_1.png"/>
    <material name="target_1" texture="target_1" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_2" type="2d" file="textures/target_2.png"/>
    <material name="target_2" texture="target_2" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_3" type="2d" file="textures/target_3.png"/>
    <material name="target_3" texture="target_3" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_4" type="2d" file="textures/target_4.png"/>
    <material name="target_4" texture="target_4" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_5" type="2d" file="textures/target_5.png"/>
    <material name="target_5" texture="target_5" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_6" type="2d" file="textures/target_6.png"/>
    <material name="target_6" texture="target_6" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_7" type="2d" file="textures/target_7.png"/>
    <material name="target_7" texture="target_7" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_8" type="2d" file="textures/target_8.png"/>
    <material name="target_8" texture="target_8" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_9" type="2d" file="textures/target_9.png"/>
    <material name="target_9" texture="target_9" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_10" type="2d" file="textures/target_10.png"/>
    <material name="target_10" texture="target_10" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_11" type="2d" file="textures/target_11.png"/>
    <material name="target_11" texture="target_11" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_12" type="2d" file="textures/target_12.png"/>
    <material name="target_12" texture="target_12" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_13" type="2d" file="textures/target_13.png"/>
    <material name="target_13" texture="target_13" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_14" type="2d" file="textures/target_14.png"/>
    <material name="target_14" texture="target_14" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_15" type="2d" file="textures/target_15.png"/>
    <material name="target_15" texture="target_15" specular="0" shininess="0" reflectance="0"/>
    <texture name="target_16" type="2d" file="textures/target_16.png"/>
    <material name="target_16" texture="target_16" specular="0" shininess="0" reflectance="0"/>
    <material name="marking" rgba="0.05 0.05 0.05 1" specular="0" shininess="0" reflectance="0"/>
    <material name="rack" rgba="0.35 0.38 0.35 1" specular="0" shininess="0" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="key" directional="true" pos="0 -0.5 1.5" dir="0.25 0.45 -1" diffuse="0.45 0.45 0.45"
           specular="0 0 0" castshadow="false"/>
    <light name="fill" directional="true" pos="0 0.5 1.5" dir="-0.3 -0.4 -1" diffuse="0.2 0.2 0.2"
           specular="0 0 0" castshadow="false"/>

    <body name="cell">
      <!-- structure: floor plate, corner posts, top rails, back panel, camera crossbar -->
      <geom name="room_floor" type="plane" pos="0 0 -0.021" size="3 3 0.1" material="room"/>
      <geom name="floor" type="box" pos="0 0 -0.01" size="0.4 0.25 0.01" material="floor"/>
      <geom name="post_fl" type="box" pos="-0.39 -0.24 0.55" size="0.01 0.01 0.55" material="frame"/>
      <geom name="post_fr" type="box" pos="0.39 -0.24 0.55" size="0.01 0.01 0.55" material="frame"/>
      <geom name="post_bl" type="box" pos="-0.39 0.24 0.55" size="0.01 0.01 0.55" material="frame"/>
      <geom name="post_br" type="box" pos="0.39 0.24 0.55" size="0.01 0.01 0.55" material="frame"/>
      <geom name="rail_f" type="box" pos="0 -0.24 1.09" size="0.38 0.01 0.01" material="frame"/>
      <geom name="rail_b" type="box" pos="0 0.24 1.09" size="0.38 0.01 0.01" material="frame"/>
      <geom name="rail_l" type="box" pos="-0.39 0 1.09" size="0.01 0.23 0.01" material="frame"/>
      <geom name="rail_r" type="box" pos="0.39 0 1.09" size="0.01 0.23 0.01" material="frame"/>
      <geom name="crossbar" type="box" pos="0 -0.42 0.48" size="0.4 0.01 0.01" material="frame"/>
      <geom name="bracket_l" type="box" pos="-0.39 -0.33 0.48" size="0.01 0.08 0.01" material="frame"/>
      <geom name="bracket_r" type="box" pos="0.39 -0.33 0.48" size="0.01 0.08 0.01" material="frame"/>
      <geom name="back_panel" type="box" pos="0 0.246 0.25" size="0.38 0.004 0.25" material="panel"/>

      <!-- artificial targets: ArUco 4x4_50 ids 0-9 as textures on 5 cm plates, black square 3.75 cm.
           (Texture filtering antialiases the marker edges; geometry markers render aliased here.) -->
      <body name="target_0" pos="-0.26 0.1 0">
        <geom name="target_0" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_0"/>
      </body>
      <body name="target_1" pos="-0.14 0.16 0">
        <geom name="target_1" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_1"/>
      </body>
      <body name="target_2" pos="0.02 -0.04 0">
        <geom name="target_2" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_2"/>
      </body>
      <body name="target_3" pos="0.2 0.18 0">
        <geom name="target_3" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_3"/>
      </body>
      <body name="target_4" pos="-0.2 0.242 0.27" euler="90 0 0">
        <geom name="target_4" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_4"/>
      </body>
      <body name="target_5" pos="0.16 0.242 0.27" euler="90 0 0">
        <geom name="target_5" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_5"/>
      </body>
      <body name="target_8" pos="0.18 0.242 0.09" euler="90 0 0">
        <geom name="target_8" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_8"/>
      </body>
      <!-- alignment fixture: four small targets (ids 13-16, black square 27 mm) in a plane through
           Q = (0, -0.16, 0.30) tilted 37 degrees up towards the external cameras, held by struts too
           thin to draw. The line L through 13 (above Q) and 14 (below) runs up that plane (a
           line along the camera baseline would be unobservable in depth); the line M through 15 and
           16 runs at 45 degrees to it. They cross at Q, between their targets (interpolated, not
           extrapolated) and in free space: goals for the servo experiments that no surface holds. -->
      <body name="target_13" pos="0 -0.076 0.412" xyaxes="1 0 0 0 0.6 0.8">
        <geom name="target_13" class="target" pos="0 0 0.001" size="0.018 0.018 0.001" material="target_13"/>
      </body>
      <body name="target_14" pos="0 -0.226 0.212" xyaxes="1 0 0 0 0.6 0.8">
        <geom name="target_14" class="target" pos="0 0 0.001" size="0.018 0.018 0.001" material="target_14"/>
      </body>
      <body name="target_15" pos="-0.084853 -0.109088 0.367882" xyaxes="1 0 0 0 0.6 0.8">
        <geom name="target_15" class="target" pos="0 0 0.001" size="0.018 0.018 0.001" material="target_15"/>
      </body>
      <body name="target_16" pos="0.113137 -0.227882 0.20949" xyaxes="1 0 0 0 0.6 0.8">
        <geom name="target_16" class="target" pos="0 0 0.001" size="0.018 0.018 0.001" material="target_16"/>
      </body>
      <body name="pedestal" pos="0 -0.18 0">
        <geom name="pedestal" type="box" pos="0 0 0.03" size="0.035 0.035 0.03" material="panel"/>
        <body name="target_9" pos="0 0 0.06">
          <geom name="target_9" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_9"/>
        </body>
      </body>

      <!-- floppy drive unit, 130 x 90 x 150 mm: a slot 96 x 6 mm, 60 mm deep, in the top face 25 mm behind
           the front; vertical side edges parallel to the disk plane (x-z). The top in front of the slot is a
           dark bezel: the slot's back lip is then one contrast edge and its ends are clean corners (a slot
           6 mm wide shows as two edges 4 px apart). The mid-grey side plates make the front face's
           vertical edges one strong edge each. Turned 25 degrees from the camera baseline: a slot along
           the baseline would give the servo one constraint in place of two (both back-projected planes
           would be one plane). The slot's end walls are dark too (light, the right camera saw them
           through the slot and its left end moved along the lip), and the bezel is 10 um thin (at 0.1 mm
           its dark end faces widened the slot's ends). The back liner runs up to the top face: 0.1 mm under
           it, a light band under the lip put the lip 0.035-0.064 px into the slot in every image -->
      <body name="drive" pos="0.18 -0.03 0" euler="0 0 -25">
        <!-- the base is one box up to the slot's floor: a seam between two boxes at the floor let a disk
             pressed on its edge slip in between them (soft contacts resolve each box on its own) -->
        <geom name="drive_base" type="box" pos="0 0.02 0.045" size="0.065 0.045 0.045" material="drive"/>
        <geom name="drive_front" type="box" pos="0 -0.0125 0.12" size="0.065 0.0125 0.03" material="drive"/>
        <geom name="drive_back" type="box" pos="0 0.0355 0.12" size="0.065 0.0295 0.03" material="drive"/>
        <geom name="drive_end_l" type="box" pos="-0.0565 0.003 0.12" size="0.0085 0.003 0.03" material="drive"/>
        <geom name="drive_end_r" type="box" pos="0.0565 0.003 0.12" size="0.0085 0.003 0.03" material="drive"/>
        <geom name="drive_side_l" type="box" pos="-0.06505 0.02 0.075" size="0.00005 0.045 0.075" material="drive_side"/>
        <geom name="drive_side_r" type="box" pos="0.06505 0.02 0.075" size="0.00005 0.045 0.075" material="drive_side"/>
        <geom name="slot_floor" class="marking" pos="0 0.003 0.09005" size="0.048 0.003 0.00005" material="slot"/>
        <geom name="slot_liner_f" class="marking" pos="0 0.00005 0.12" size="0.048 0.00005 0.0299" material="slot"/>
        <geom name="slot_liner_b" class="marking" pos="0 0.00595 0.12" size="0.048 0.00005 0.03" material="slot"/>
        <geom name="slot_liner_l" class="marking" pos="-0.04795 0.003 0.12" size="0.00005 0.0029 0.03" material="slot"/>
        <geom name="slot_liner_r" class="marking" pos="0.04795 0.003 0.12" size="0.00005 0.0029 0.03" material="slot"/>
        <geom name="bezel" class="marking" pos="0 -0.0125 0.150005" size="0.048 0.0125 0.000005" material="slot"/>
        <body name="target_6" pos="0 -0.025 0.045" euler="90 0 0">
          <geom name="target_6" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_6"/>
        </body>
      </body>

      <!-- stowage rack for the disk -->
      <body name="rack" pos="0.3 0.14 0">
        <geom name="rack_l" type="box" pos="-0.006 0 0.015" size="0.004 0.055 0.015" material="rack"/>
        <geom name="rack_r" type="box" pos="0.006 0 0.015" size="0.004 0.055 0.015" material="rack"/>
        <geom name="rack_base" type="box" pos="0 0 0.002" size="0.012 0.055 0.002" material="rack"/>
      </body>

      <!-- external stereo cameras on pan-tilt heads, baseline 0.4 m -->
      <body name="head_l" pos="-0.2 -0.42 0.5" euler="0 0 -27.15">
        <geom name="head_l_mount" type="cylinder" size="0.02 0.01" material="frame"/>
        <body name="head_l_pan" pos="0 0 0.02">
          <joint name="head_l_pan" axis="0 0 1" range="-60 60" damping="0.2"/>
          <geom name="head_l_yoke" type="box" pos="0 0 0.015" size="0.025 0.012 0.015" material="frame"/>
          <body name="head_l_tilt" pos="0 0 0.04" euler="-36.15 0 0">
            <joint name="head_l_tilt" axis="1 0 0" range="-45 45" damping="0.2"/>
            <geom name="head_l_body" type="box" size="0.02 0.03 0.018" material="palm"/>
            <geom name="head_l_lens" type="cylinder" pos="0 0.032 0" euler="90 0 0" size="0.01 0.004" material="lens"/>
            <camera name="ext_left" pos="0 0.036 0" xyaxes="1 0 0 0 0 1" fovy="50"/>
          </body>
        </body>
      </body>
      <body name="head_r" pos="0.2 -0.42 0.5" euler="0 0 27.15">
        <geom name="head_r_mount" type="cylinder" size="0.02 0.01" material="frame"/>
        <body name="head_r_pan" pos="0 0 0.02">
          <joint name="head_r_pan" axis="0 0 1" range="-60 60" damping="0.2"/>
          <geom name="head_r_yoke" type="box" pos="0 0 0.015" size="0.025 0.012 0.015" material="frame"/>
          <body name="head_r_tilt" pos="0 0 0.04" euler="-36.15 0 0">
            <joint name="head_r_tilt" axis="1 0 0" range="-45 45" damping="0.2"/>
            <geom name="head_r_body" type="box" size="0.02 0.03 0.018" material="palm"/>
            <geom name="head_r_lens" type="cylinder" pos="0 0.032 0" euler="90 0 0" size="0.01 0.004" material="lens"/>
            <camera name="ext_right" pos="0 0.036 0" xyaxes="1 0 0 0 0 1" fovy="50"/>
          </body>
        </body>
      </body>

      <!-- the 6-DOF arm: shoulder at 0.2 m, upper arm 0.30, forearm 0.26 to the wrist centre -->
      <body name="base" pos="0 0.14 0">
        <geom name="base" type="cylinder" pos="0 0 0.04" size="0.07 0.04" material="joint"/>
        <body name="link1" pos="0 0 0.08" gravcomp="1">
          <joint name="j1" class="arm" axis="0 0 1" range="-170 170"/>
          <geom name="link1" type="cylinder" pos="0 0 0.055" size="0.05 0.055" material="arm"/>
          <body name="link2" pos="0 0 0.12" gravcomp="1">
            <joint name="j2" class="arm" axis="0 1 0" range="-120 120"/>
            <geom name="shoulder" type="cylinder" euler="90 0 0" size="0.048 0.05" material="joint"/>
            <geom name="upper_arm" type="capsule" fromto="0 0 0.03 0 0 0.27" size="0.036" material="arm"/>
            <body name="link3" pos="0 0 0.3" gravcomp="1">
              <joint name="j3" class="arm" axis="0 1 0" range="-150 150"/>
              <geom name="elbow" type="cylinder" euler="90 0 0" size="0.04 0.042" material="joint"/>
              <geom name="forearm" type="capsule" fromto="0 0 0.03 0 0 0.15" size="0.03" material="arm"/>
              <body name="link4" pos="0 0 0.16" gravcomp="1">
                <joint name="j4" class="wrist" axis="0 0 1" range="-170 170"/>
                <geom name="wrist1" type="cylinder" pos="0 0 0.04" size="0.03 0.04" material="arm"/>
                <body name="link5" pos="0 0 0.1" gravcomp="1">
                  <joint name="j5" class="wrist" axis="0 1 0" range="-120 120"/>
                  <geom name="wrist2" type="cylinder" euler="90 0 0" size="0.03 0.034" material="joint"/>
                  <body name="link6" pos="0 0 0.05" gravcomp="1">
                    <joint name="j6" class="wrist" axis="0 0 1" range="-180 180"/>
                    <geom name="flange" type="cylinder" pos="0 0 0.015" size="0.032 0.015" material="joint"/>
                    <!-- the palm carries the gripper; the wrist F/T sensor measures palm-to-flange load -->
                    <body name="palm" pos="0 0 0.03" gravcomp="1">
                      <site name="ft" pos="0 0 0"/>
                      <site name="tool" pos="0 0 0.09"/>
                      <geom name="palm" type="box" pos="0 0 0.015" size="0.045 0.03 0.015" material="palm"/>
                      <geom name="palm_cam_l" type="box" pos="-0.03 -0.04 0.012" size="0.012 0.01 0.012" material="palm"/>
                      <geom name="palm_cam_r" type="box" pos="0.03 -0.04 0.012" size="0.012 0.01 0.012" material="palm"/>
                      <camera name="palm_left" pos="-0.03 -0.04 0.025" xyaxes="1 0 0 0 -0.98481 0.17365" fovy="70"/>
                      <camera name="palm_right" pos="0.03 -0.04 0.025" xyaxes="1 0 0 0 -0.98481 0.17365" fovy="70"/>
                      <!-- tool plate: three small targets (ids 10-12) above the palm, facing the external
                           cameras (tilted 37 degrees up), clear of the fingers: the manipulator's points P, R
                           (70 mm up the plate) and S (70 mm across it); massless, so the arm stays as tuned -->
                      <body name="tool_plate" pos="-0.06 0 -0.05" xyaxes="0 1 0 0.6 0 -0.8">
                        <geom name="tool_plate" type="box" pos="0.035 0.035 -0.002" size="0.053 0.053 0.001" material="panel" contype="0" conaffinity="0" mass="0"/>
                        <body name="target_10" pos="0 0 0">
                          <geom name="target_10" class="target" pos="0 0 0.001" size="0.018 0.018 0.001" material="target_10" mass="0"/>
                        </body>
                        <body name="target_11" pos="0.07 0 0">
                          <geom name="target_11" class="target" pos="0 0 0.001" size="0.018 0.018 0.001" material="target_11" mass="0"/>
                        </body>
                        <body name="target_12" pos="0 0.07 0">
                          <geom name="target_12" class="target" pos="0 0 0.001" size="0.018 0.018 0.001" material="target_12" mass="0"/>
                        </body>
                      </body>
                      <body name="finger_l" pos="-0.0015 0 0.03" gravcomp="1">
                        <joint name="finger_l" type="slide" axis="-1 0 0" range="0 0.04" damping="5"/>
                        <geom name="finger_l" type="box" pos="-0.006 0 0.035" size="0.006 0.012 0.035" material="finger"/>
                        <site name="rf_l_front" pos="-0.006 -0.008 0.0695"/>
                        <site name="rf_l_back" pos="-0.006 0.008 0.0695"/>
                      </body>
                      <body name="finger_r" pos="0.0015 0 0.03" gravcomp="1">
                        <joint name="finger_r" type="slide" axis="1 0 0" range="0 0.04" damping="5"/>
                        <geom name="finger_r" type="box" pos="0.006 0 0.035" size="0.006 0.012 0.035" material="finger"/>
                        <site name="rf_r_front" pos="0.006 -0.008 0.0695"/>
                        <site name="rf_r_back" pos="0.006 0.008 0.0695"/>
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

    <!-- a disk of 90 x 94 x 0.5 mm (thin enough that its top and side faces do not show as second edges): x across its thickness, y along the slot, z along insertion
         (+z is the shutter end that goes in first) -->
    <body name="disk" pos="0.3 0.14 0.052" gravcomp="1">
      <freejoint name="disk"/>
      <!-- its contacts as stiff as the weld that holds it (2 timesteps): at the default a 20 g disk sank
           0.3 mm into a wall for 0.3 N -->
      <geom name="disk" type="box" size="0.00025 0.045 0.047" material="disk" mass="0.02" priority="1" solref="0.004 1"/>
      <!-- the front is plain but for a label in the middle: its edges stand 15 mm clear of the fingertips and
           of the disk's own edges (an edge window searches 10 px, about 12 mm); the shutter is on the back -->
      <geom name="shutter_back" class="marking" material="shutter" pos="0.0003 0 0.02" size="0.00005 0.012 0.01"/>
      <geom name="disk_label" class="marking" material="label" pos="-0.0003 0 0.0075" size="0.00005 0.02 0.0125"/>
    </body>
    <!-- orbit replaceable unit with grasp handle and the line markings l1, l2 of the paper's fig. 5; free, so
         a grasp can lift it: 0.28 kg on a rubber-gripped bar, the gripper's 9 N squeeze holds it five times over.
         The markings are where the fingertips land on a centred grasp, so that at touchdown, when the
         fingertips and the markings lie in one plane, their images coincide whatever the calibration:
         l1's edge under the fingertips' front edges (the horizon), l2's edge under the left finger's
         inner face, P1 (their meet) under that fingertip's front inner corner, with the fingers open 28 mm
         each as the oru scene has them (at 30 the left palm camera sees the finger's inner face as a
         sliver beside its edge). -->
    <body name="oru" pos="-0.14 -0.05 0">
      <freejoint name="oru"/>
      <geom name="oru_box" type="box" pos="0 0 0.035" size="0.07 0.05 0.035" material="oru" mass="0.25"/>
      <geom name="handle_post_l" type="box" pos="-0.04 0 0.09" size="0.005 0.005 0.02" material="handle" mass="0.005"/>
      <geom name="handle_post_r" type="box" pos="0.04 0 0.09" size="0.005 0.005 0.02" material="handle" mass="0.005"/>
      <geom name="handle_bar" type="box" pos="0 0 0.11" size="0.045 0.005 0.005" material="handle" mass="0.01" friction="1.5 0.02 0.001"/>
      <body name="target_7" pos="0 -0.05 0.035" euler="90 0 0">
        <geom name="target_7" class="target" pos="0 0 0.001" size="0.025 0.025 0.001" material="target_7"/>
      </body>
      <geom name="marking_l1" class="marking" pos="-0.017 0 0.0701" size="0.005 0.05 0.0001"/>
      <!-- l2 stops 10 mm short of the top's sides: at full length it came within the windows of the
           top's front corners -->
      <geom name="marking_l2" class="marking" pos="0 -0.0345 0.0701" size="0.06 0.005 0.0001"/>
    </body>
  </worldbody>

  <!-- scenarios: arm joints from IK for the palm poses named in sim/scenarios.py; the disk's free
       joint is placed by World.reset from whichever weld the scenario activates -->
  <keyframe>
    <key name="home" qpos="0 0 0 0 -1.570796 0.349066 1.22173 0.0 1.570796 0.0 0.03 0.03 0.3 0.14 0.052 1 0 0 0 -0.14 -0.05 0 1 0 0 0" ctrl="0 0 0 0 0 0 0.03 0 0 0 0"/>
    <key name="floppy" qpos="-0.244346 0 -0.314159 0 -0.771503 0.058222 1.495234 0.0 1.588137 1.165813 0.0 0.0 0.3 0.14 0.052 1 0 0 0 -0.14 -0.05 0 1 0 0 0" ctrl="0 0 0 0 0 0 0.0 -0.244346 0 -0.314159 0"/>
    <key name="oru" qpos="0 0 0 0 -2.11122 -0.066375 1.867432 0.0 1.340535 -0.68005 0.028 0.028 0.3 0.14 0.052 1 0 0 0 -0.14 -0.05 0 1 0 0 0" ctrl="0 0 0 0 0 0 0.028 0 0 0 0"/>
  </keyframe>

  <contact>
    <exclude body1="disk" body2="palm"/>
    <exclude body1="disk" body2="finger_l"/>
    <exclude body1="disk" body2="finger_r"/>
    <exclude body1="disk" body2="rack"/>
    <exclude body1="cell" body2="link1"/>
    <exclude body1="link3" body2="link5"/>
    <exclude body1="link4" body2="link6"/>
    <exclude body1="link4" body2="palm"/>
  </contact>

  <equality>
    <!-- exactly one of these is active: the disk is in the gripper or in its rack -->
    <weld name="disk_in_gripper" body1="palm" body2="disk" relpose="0 0 0.127 1 0 0 0" solref="0.004 1"/>
    <weld name="disk_in_rack" body1="rack" body2="disk" relpose="0 0 0.052 1 0 0 0" solref="0.004 1"/>
    <joint name="fingers" joint1="finger_l" joint2="finger_r" solref="0.005 1"/>
  </equality>

  <actuator>
    <velocity name="j1" class="arm" joint="j1" ctrlrange="-1.2 1.2"/>
    <velocity name="j2" class="arm" joint="j2" ctrlrange="-1.2 1.2"/>
    <velocity name="j3" class="arm" joint="j3" ctrlrange="-1.5 1.5"/>
    <velocity name="j4" class="wrist" joint="j4" ctrlrange="-2.0 2.0"/>
    <velocity name="j5" class="wrist" joint="j5" ctrlrange="-2.0 2.0"/>
    <velocity name="j6" class="wrist" joint="j6" ctrlrange="-2.5 2.5"/>
    <position name="gripper" joint="finger_l" kp="400" ctrlrange="-0.02 0.04" forcerange="-40 40"/>
    <position name="head_l_pan" joint="head_l_pan" kp="8" ctrlrange="-1.0472 1.0472"/>
    <position name="head_l_tilt" joint="head_l_tilt" kp="8" ctrlrange="-0.7854 0.7854"/>
    <position name="head_r_pan" joint="head_r_pan" kp="8" ctrlrange="-1.0472 1.0472"/>
    <position name="head_r_tilt" joint="head_r_tilt" kp="8" ctrlrange="-0.7854 0.7854"/>
  </actuator>

  <sensor>
    <force name="wrist_force" site="ft"/>
    <torque name="wrist_torque" site="ft"/>
    <rangefinder name="rf_l_front" site="rf_l_front"/>
    <rangefinder name="rf_l_back" site="rf_l_back"/>
    <rangefinder name="rf_r_front" site="rf_r_front"/>
    <rangefinder name="rf_r_back" site="rf_r_back"/>
  </sensor>
</mujoco>
