<!-- ExoRehab pam3: the 3-DOF PAM-driven upper-limb exoskeleton of seed 000 (left arm), with the patient's arm.
     World frame of the device: x forward, y lateral (left), z up. Lengths in m, masses in kg, inertias in kg m^2.
     These numbers are the default sizing (75 kg adult, upper arm 320 mm, forearm 251 mm, L1 = 210 mm);
     sim/devices/pam3.py rewrites lengths, masses and inertias from the patient's Sizing.
     Every number is derived in README.md beside this file. -->
<mujoco model="pam3">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="pam3">
      <joint type="hinge" limited="true" damping="1.2" armature="0.002" solreflimit="0.004 1" solimplimit="0.95 0.99 0.001"/>
      <default class="visual">
        <geom type="capsule" group="2" contype="0" conaffinity="0" density="0"/>
        <default class="exo_visual">
          <geom rgba="0.55 0.58 0.62 1" size="0.012"/>
        </default>
        <default class="arm_visual">
          <geom rgba="0.93 0.76 0.64 0.6" size="0.04"/>
        </default>
        <default class="pam_visual">
          <geom rgba="0.15 0.35 0.75 1" size="0.01"/>
        </default>
      </default>
      <site group="3" rgba="1 0.2 0.2 1" size="0.012"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 1.2" childclass="pam3">
      <!-- back frame (fixed): carries PAM1 and its pulley -->
      <geom name="back_frame" class="exo_visual" fromto="-0.06 0 0.09 -0.06 0 -0.35"/>
      <geom name="pulley" class="exo_visual" type="cylinder" size="0.012 0.006" pos="0 0 0.09" euler="90 0 0"/>
      <geom name="pam1" class="pam_visual" fromto="-0.012 0.0 0.09 -0.012 0.0 -0.2"/>
      <body name="link1">
        <!-- link 1 (seed Fig. 7: OB-BC-CD-DE): abduction axis along x through the base origin O -->
        <joint name="shoulder_abduction" axis="1 0 0" range="0 47.7"/>
        <inertial pos="0.105 0.05 0" mass="1.2" diaginertia="0.00244 0.00466 0.00477"/>
        <geom name="link1_frame" class="exo_visual" fromto="0 0 0 0.21 0.06 0"/>
        <site name="pam1_anchor" pos="0 0.0492 -0.0087"/>
        <body name="link2" pos="0.21 0.06 0">
          <!-- link 2: upper-arm link, shoulder flexion axis -y through the shoulder centre -->
          <joint name="shoulder_flexion" axis="0 -1 0" range="0 78.6"/>
          <inertial pos="0 0 -0.16" mass="0.9" diaginertia="0.00768 0.00768 0.000405"/>
          <geom name="link2_bar" class="exo_visual" fromto="0 0 0 0 0 -0.32"/>
          <geom name="pam2" class="pam_visual" fromto="0.02 0 -0.02 0.02 0 -0.22"/>
          <body name="patient_upper_arm" pos="0 0 -0.13952">
            <inertial pos="0 0 0" mass="2.1" diaginertia="0.022296 0.022296 0.005368"/>
            <geom name="upper_arm_skin" class="arm_visual" fromto="0 0 0.13952 0 0 -0.18048"/>
          </body>
          <body name="link3" pos="0 0 -0.32">
            <!-- link 3: forearm link, elbow flexion axis -y -->
            <joint name="elbow_flexion" axis="0 -1 0" range="0 105.6" damping="0.6"/>
            <inertial pos="0 0 -0.1255" mass="0.5" diaginertia="0.002625 0.002625 0.000225"/>
            <geom name="link3_bar" class="exo_visual" fromto="0 0 0 0 0 -0.251"/>
            <geom name="pam3" class="pam_visual" fromto="0.018 0 -0.01 0.018 0 -0.2"/>
            <body name="patient_forearm_hand" pos="0 0 -0.17118">
              <inertial pos="0 0 0" mass="1.65" diaginertia="0.022768 0.022768 0.001522"/>
              <geom name="forearm_skin" class="arm_visual" size="0.032" fromto="0 0 0.17118 0 0 -0.07982"/>
            </body>
            <site name="hand" pos="0 0 -0.251"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <keyframe>
    <key name="home" qpos="0 0 0"/>
  </keyframe>
</mujoco>
