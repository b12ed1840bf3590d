<!--
  so101_catch_rolling: a ball rolls across the table in front of the SO-101 at a random
  speed and heading; the arm stops it against its fixed finger, grasps it, and drops it
  into a basket. The ball's launch, its rolling resistance, the table's bumps and the
  basket's place are set by the task (sim_host/tasks/so101_catch_rolling.cpp); the basket
  is a mocap body, so its pose lives in mjData and copies with it.

  Numbers and their sources:
  - Ball: 35 mm diameter, 20 g (a solid plastic / rubber toy ball; density 890 kg/m^3,
    polypropylene-like). The SO-101 model's grasp tests lift a 3.5 cm 20 g ball
    (docs/so101-model.md), so the hand can hold it. condim 3 (sliding friction only):
    MuJoCo's rolling friction is a model constant, while the rolling resistance here is
    drawn per episode, so the task applies it as a force (see the task).
  - Table: friction 0.8 (plastic on laminate, an engineering estimate; the ball rolls
    without slipping at these speeds either way).
  - Basket: a low box without a floor (the table is its floor): 70 mm square inside,
    4 mm walls, 30 mm high, i.e. lower than the 75 mm carry height of the ee and higher
    than the ball's centre, so a ball dropped in stays in.
-->
<mujoco model="so101_catch_rolling">
  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler" cone="elliptic" impratio="10"/>
  <include file="so101_body.xml"/>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.55 0.55 0.55" rgb2="0.45 0.45 0.45"/>
    <material name="table" texture="grid" texrepeat="10 10" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="top" pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="1 1 0.05" material="table" friction="0.8 0.005 0.0001"/>
    <body name="ball" pos="0.2 0.16 0.0175">
      <freejoint name="ball"/>
      <geom name="ball" type="sphere" size="0.0175" mass="0.02" condim="3" friction="1 0.005 0.0001" rgba="0.9 0.3 0.2 1"/>
    </body>
    <!-- Basket: four walls around a 70 mm square, 30 mm high. -->
    <body name="basket" mocap="true" pos="0.1 0.17 0">
      <geom name="basket_px" type="box" pos="0.037 0 0.015" size="0.002 0.039 0.015" rgba="0.3 0.5 0.8 1"/>
      <geom name="basket_nx" type="box" pos="-0.037 0 0.015" size="0.002 0.039 0.015" rgba="0.3 0.5 0.8 1"/>
      <geom name="basket_py" type="box" pos="0 0.037 0.015" size="0.035 0.002 0.015" rgba="0.3 0.5 0.8 1"/>
      <geom name="basket_ny" type="box" pos="0 -0.037 0.015" size="0.035 0.002 0.015" rgba="0.3 0.5 0.8 1"/>
    </body>
  </worldbody>
</mujoco>
