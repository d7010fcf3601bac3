<!--
  DelFly II in the Open Jet Facility. MuJoCo world: x upstream (x_w), y = -y_w, z up (-z_w); the
  set-point is the origin. The vehicle's local axes are the body frame f (x to the nose, y starboard,
  z opposite the fin), so its geometry is drawn with the fin towards -z. Mass and inertia are
  overwritten from AirframeParams at load. Nothing collides: the safety box ends an episode.
  The block between the vehicle markers is replicated for batched simulation.
-->
<mujoco model="delfly_tunnel">
  <compiler angle="degree"/>
  <option timestep="0.00208333333" integrator="Euler">
    <!-- free bodies only, driven by applied wrenches: skip every pipeline stage that has nothing to do -->
    <flag contact="disable" constraint="disable" actuation="disable" warmstart="disable" filterparent="disable"
          midphase="disable" spring="disable" damper="disable" sensor="disable" eulerdamp="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.27 0.3" rgb2="0.32 0.34 0.37" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
    <material name="wing" rgba="0.85 0.85 0.8 0.55"/>
    <material name="tail" rgba="0.2 0.2 0.22 0.9"/>
    <material name="fuselage" rgba="0.1 0.1 0.1 1"/>
    <material name="marker" rgba="1 0.1 0.1 1" emission="1"/>
    <material name="nozzle" rgba="0.55 0.58 0.62 1"/>
    <material name="piv_sheet" rgba="0.1 0.9 0.2 0.06" emission="0.4"/>
    <material name="piv_fov" rgba="0.2 1 0.3 0.9" emission="1"/>
    <texture name="hall" type="skybox" builtin="gradient" rgb1="0.45 0.48 0.52" rgb2="0.22 0.24 0.27" width="256" height="256"/>
  </asset>
  <worldbody>
    <light pos="0 -1 2.5" dir="0 0.3 -1"/>
    <!-- cameras: "track" (in the vehicle, below) follows it; "side" is the paper's figures' view
         of the set-point from starboard; "behind" looks upstream through the PIV sheet at the
         wake's side of the vehicle; "wide" shows the whole test section -->
    <camera name="side" pos="0.05 -1.1 0.05" xyaxes="1 0 0 0 0.05 1" fovy="40"/>
    <camera name="behind" pos="-1.3 0 0.12" xyaxes="0 -1 0 0.09 0 1" fovy="35"/>
    <camera name="wide" pos="-2.2 -2.6 0.9" xyaxes="0.76 -0.65 0 0.2 0.23 0.95" fovy="45"/>
    <geom name="floor" type="plane" pos="0 0 -1.4" size="4 4 0.1" material="floor"/>
    <!-- nozzle exit of the open jet, 2.85 m x 2.85 m, 1.2 m upstream of the set-point -->
    <geom name="nozzle_top" type="box" pos="1.2 0 1.45" size="0.05 1.5 0.05" material="nozzle"/>
    <geom name="nozzle_bottom" type="box" pos="1.2 0 -1.4" size="0.05 1.5 0.05" material="nozzle"/>
    <geom name="nozzle_left" type="box" pos="1.2 1.45 0.025" size="0.05 0.05 1.475" material="nozzle"/>
    <geom name="nozzle_right" type="box" pos="1.2 -1.45 0.025" size="0.05 0.05 1.475" material="nozzle"/>
    <!-- the PIV plane, normal to the stream 150 mm downstream of the tail at the 1.2 m/s trim
         (pitch 50 deg: the tail 0.11 m downstream of the set-point): the laser sheet, and in it
         the cameras' 170 mm x 170 mm field of view on the starboard half-wings' wake (y_w 0 to
         0.17 m; MuJoCo's y = -y_w) -->
    <geom name="piv_sheet" type="box" pos="-0.26 0 0" size="0.0005 0.25 0.25" material="piv_sheet"/>
    <geom name="piv_fov_top" type="box" pos="-0.26 -0.085 0.085" size="0.001 0.087 0.002" material="piv_fov"/>
    <geom name="piv_fov_bottom" type="box" pos="-0.26 -0.085 -0.085" size="0.001 0.087 0.002" material="piv_fov"/>
    <geom name="piv_fov_port" type="box" pos="-0.26 0 0" size="0.001 0.002 0.087" material="piv_fov"/>
    <geom name="piv_fov_starboard" type="box" pos="-0.26 -0.17 0" size="0.001 0.002 0.087" material="piv_fov"/>
    <!-- vehicle:begin -->
    <body name="delfly" pos="0 0 0">
      <freejoint name="delfly_root"/>
      <!-- follows the vehicle's position (not its rotation), from starboard and a little above -->
      <camera name="track" mode="trackcom" pos="0.02 -0.75 0.12" xyaxes="1 0 0 0 0.16 1" fovy="35"/>
      <inertial pos="0 0 0" mass="0.023" diaginertia="3e-5 1.3e-4 1.25e-4"/>
      <geom name="fuselage" type="capsule" fromto="0.06 0 0 -0.17 0 0" size="0.003" material="fuselage" mass="0"/>
      <!-- the X-wing: four wings hinged at the root along the fuselage (render model only: the
           physics model keeps the free body alone); posed from the flap phase, "upper" = -z -->
      <body name="wing_upper_starboard" pos="0.03 0 -0.002">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="wing_upper_starboard" type="hinge" axis="1 0 0"/>
        <geom type="box" pos="-0.04 0.07 0" size="0.04 0.07 0.0004" material="wing" mass="0"/>
      </body>
      <body name="wing_lower_starboard" pos="0.03 0 0.002">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="wing_lower_starboard" type="hinge" axis="1 0 0"/>
        <geom type="box" pos="-0.04 0.07 0" size="0.04 0.07 0.0004" material="wing" mass="0"/>
      </body>
      <body name="wing_upper_port" pos="0.03 0 -0.002">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="wing_upper_port" type="hinge" axis="1 0 0"/>
        <geom type="box" pos="-0.04 -0.07 0" size="0.04 0.07 0.0004" material="wing" mass="0"/>
      </body>
      <body name="wing_lower_port" pos="0.03 0 0.002">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="wing_lower_port" type="hinge" axis="1 0 0"/>
        <geom type="box" pos="-0.04 -0.07 0" size="0.04 0.07 0.0004" material="wing" mass="0"/>
      </body>
      <!-- the tail: elevator (about y) and rudder (about z) hinged at their leading edges -->
      <body name="elevator" pos="-0.125 0 0">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="elevator" type="hinge" axis="0 1 0"/>
        <geom type="box" pos="-0.025 0 0" size="0.025 0.07 0.0005" material="tail" mass="0"/>
      </body>
      <body name="rudder" pos="-0.125 0 0">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-12 1e-12 1e-12"/>
        <joint name="rudder" type="hinge" axis="0 0 1"/>
        <geom type="box" pos="-0.025 0 -0.035" size="0.025 0.0005 0.035" material="tail" mass="0"/>
      </body>
      <geom name="marker_nose" type="sphere" pos="0.06 0 0" size="0.004" material="marker" mass="0"/>
      <geom name="marker_tail_l" type="sphere" pos="-0.16 0.06 0" size="0.004" material="marker" mass="0"/>
      <geom name="marker_tail_r" type="sphere" pos="-0.16 -0.06 0" size="0.004" material="marker" mass="0"/>
      <geom name="marker_fin" type="sphere" pos="-0.16 0 -0.065" size="0.004" material="marker" mass="0"/>
    </body>
    <!-- vehicle:end -->
    <!-- the set-point, moved to the env's set-point when a frame is drawn -->
    <body name="set_point" mocap="true" pos="0 0 0">
      <geom name="set_point" type="sphere" size="0.008" rgba="1 0.85 0.1 0.8" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
