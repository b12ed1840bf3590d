<!--
  so101_usb_insert: unplug a USB-A-like plug from port A of a two-port hub and insert it
  into port B (precision). The hub is a mocap body: its pose (random position and yaw,
  the bump) lives in mjData and copies with it (sim_host/tasks/so101_usb_insert.cpp,
  docs/task-so101_usb_insert.md).

  Dimensions:
    plug shell 12.0 x 4.5 mm, 12 mm long (the USB Standard-A plug's metal shell section
    and mating length); overmold (the body the gripper holds) 20 x 12 x 22 mm, a typical
    moulded cable plug; cable relief and stub, see below. Masses (engineering estimates):
    shell 3 g, overmold 7 g, relief 1 g, cable stub 5 g: 16 g.
    receptacle (port) 13.4 x 5.9 mm, 13 mm deep: 0.7 mm clearance per side (a real
    receptacle leaves a few tenths of a mm around the shell and centres it with spring
    tabs; the tabs are not geometry here, see the latch in the task), behind a
    2 mm x 45 deg lead-in chamfer at the mouth. 0.7 mm is about two encoder counts of the
    shoulder at 0.2 m reach (0.088 deg per count): the fit is at the SO-101's precision.
    The overmold rests on the hub face around the chamfered mouth when seated (tip 1 mm
    above the port floor).
  Hub: 30 x 80 x 20 mm (a small two-port hub / board block), the two ports 40 mm apart
  along its long (local y) axis, each port's long side along local y. Hub frame origin at
  the hub's centre on the table, z up. 40 mm is more than the largest bump (30 mm) plus
  a port's half length, so a plug lowered where port B was never lands in port A.
  Friction: nickel-plated steel shell on the receptacle 0.3 (steel on steel, lubricated
  to dry: 0.15-0.6, engineering tables); PVC/TPE overmold 1.0 (the fingers' own
  friction, 1.5, is used in finger contacts: the arm's geoms have priority).
  Contact stiffness: plug and hub geoms use solref 0.004 1 (MuJoCo's default 0.02 s time
  constant let a 2.5 N pull sink the 16 g plug 2 mm into the port floor, measured).
  Generated geometry of the hub: one base slab under both ports (floor 7 mm above the
  table), per port four walls up to the chamfer, four walls set back by the chamfer in
  its top 2 mm, four 45 deg prisms forming the chamfer.
-->
<mujoco model="so101_usb_insert">
  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler" cone="elliptic" impratio="10"/>
  <include file="so101_body.xml"/>
  <default>
    <default class="hub">
      <geom type="box" friction="0.3 0.005 0.0001" solref="0.004 1" rgba="0.25 0.25 0.3 1"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.55 0.55 0.55" rgb2="0.45 0.45 0.45"/>
    <material name="table" texture="grid" texrepeat="10 10" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="top" pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="1 1 0.05" material="table" friction="0.8 0.005 0.0001"/>
    <!-- Plug: frame origin at the centre of the shell's tip (its front face), local x
         the thin (4.5 mm) axis, along which the jaw closes on the 12 mm overmold. -->
    <body name="plug" pos="0.2 -0.02 0.008">
      <freejoint name="plug"/>
      <geom name="plug_shell" type="box" pos="0 0 0.006" size="0.00225 0.006 0.006" mass="0.003" condim="4" friction="0.3 0.005 0.0001" solref="0.004 1" rgba="0.8 0.8 0.85 1"/>
      <geom name="plug_body" type="box" pos="0 0 0.023" size="0.006 0.010 0.011" mass="0.007" condim="4" friction="1 0.005 0.0001" solref="0.004 1" rgba="0.1 0.1 0.1 1"/>
      <!-- The cable: a strain relief straight up from the overmold, then the cable bending
           over sideways (along local +y, in the slot between the fingers). Its 5 g at
           21.5 mm off the axis stand for the part of the hanging cable's weight (a USB
           2.0 cable weighs 20-40 g/m) that the plug carries through the cable's bending
           stiffness (engineering estimate). They put the centre of mass 6.7 mm off the
           axis, beyond the tip's 6 mm half length: like a real cabled plug, a plug let go
           anywhere but in a port falls over (seated, the overmold's 10 mm half length on
           the hub face holds it up). -->
      <geom name="plug_relief" type="capsule" fromto="0 0 0.034 0 0 0.037" size="0.003" mass="0.001" condim="3" friction="1 0.005 0.0001" rgba="0.1 0.1 0.1 1"/>
      <geom name="plug_cable" type="capsule" fromto="0 0.003 0.037 0 0.040 0.037" size="0.002" mass="0.005" condim="3" friction="1 0.005 0.0001" rgba="0.1 0.1 0.1 1"/>
    </body>
    <body name="hub" mocap="true" pos="0.2 0 0">
      <geom name="base" class="hub" pos="0.00000 0.00000 0.00350" size="0.01500 0.04000 0.00350"/>
      <geom name="p0_lo_px" class="hub" pos="0.00898 -0.02000 0.01250" size="0.00602 0.02000 0.00550"/>
      <geom name="p0_lo_nx" class="hub" pos="-0.00898 -0.02000 0.01250" size="0.00602 0.02000 0.00550"/>
      <geom name="p0_lo_py" class="hub" pos="0.00000 -0.00665 0.01250" size="0.00295 0.00665 0.00550"/>
      <geom name="p0_lo_ny" class="hub" pos="0.00000 -0.03335 0.01250" size="0.00295 0.00665 0.00550"/>
      <geom name="p0_hi_px" class="hub" pos="0.00997 -0.02000 0.01900" size="0.00502 0.02000 0.00100"/>
      <geom name="p0_hi_nx" class="hub" pos="-0.00997 -0.02000 0.01900" size="0.00502 0.02000 0.00100"/>
      <geom name="p0_hi_py" class="hub" pos="0.00000 -0.00565 0.01900" size="0.00495 0.00565 0.00100"/>
      <geom name="p0_hi_ny" class="hub" pos="0.00000 -0.03435 0.01900" size="0.00495 0.00565 0.00100"/>
      <geom name="p0_ch_px" class="hub" pos="0.00495 -0.02000 0.01800" size="0.00141 0.00870 0.00141" quat="0.9238795 0 0.3826834 0"/>
      <geom name="p0_ch_nx" class="hub" pos="-0.00495 -0.02000 0.01800" size="0.00141 0.00870 0.00141" quat="0.9238795 0 0.3826834 0"/>
      <geom name="p0_ch_py" class="hub" pos="0.00000 -0.01130 0.01800" size="0.00495 0.00141 0.00141" quat="0.9238795 0.3826834 0 0"/>
      <geom name="p0_ch_ny" class="hub" pos="0.00000 -0.02870 0.01800" size="0.00495 0.00141 0.00141" quat="0.9238795 0.3826834 0 0"/>
      <geom name="p1_lo_px" class="hub" pos="0.00898 0.02000 0.01250" size="0.00602 0.02000 0.00550"/>
      <geom name="p1_lo_nx" class="hub" pos="-0.00898 0.02000 0.01250" size="0.00602 0.02000 0.00550"/>
      <geom name="p1_lo_py" class="hub" pos="0.00000 0.03335 0.01250" size="0.00295 0.00665 0.00550"/>
      <geom name="p1_lo_ny" class="hub" pos="0.00000 0.00665 0.01250" size="0.00295 0.00665 0.00550"/>
      <geom name="p1_hi_px" class="hub" pos="0.00997 0.02000 0.01900" size="0.00502 0.02000 0.00100"/>
      <geom name="p1_hi_nx" class="hub" pos="-0.00997 0.02000 0.01900" size="0.00502 0.02000 0.00100"/>
      <geom name="p1_hi_py" class="hub" pos="0.00000 0.03435 0.01900" size="0.00495 0.00565 0.00100"/>
      <geom name="p1_hi_ny" class="hub" pos="0.00000 0.00565 0.01900" size="0.00495 0.00565 0.00100"/>
      <geom name="p1_ch_px" class="hub" pos="0.00495 0.02000 0.01800" size="0.00141 0.00870 0.00141" quat="0.9238795 0 0.3826834 0"/>
      <geom name="p1_ch_nx" class="hub" pos="-0.00495 0.02000 0.01800" size="0.00141 0.00870 0.00141" quat="0.9238795 0 0.3826834 0"/>
      <geom name="p1_ch_py" class="hub" pos="0.00000 0.02870 0.01800" size="0.00495 0.00141 0.00141" quat="0.9238795 0.3826834 0 0"/>
      <geom name="p1_ch_ny" class="hub" pos="0.00000 0.01130 0.01800" size="0.00495 0.00141 0.00141" quat="0.9238795 0.3826834 0 0"/>
    </body>
  </worldbody>
</mujoco>
