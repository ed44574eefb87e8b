<!--
  hpr's MuJoCo scene template (MuJoCo >= 4.0.1).

  validation/scene.py loads this file with mujoco.MjSpec.from_string and adds, in code:
  the object (a free body of CoACD convex hulls, class "object", mass and inertia set
  explicitly from the true mesh), the hand (one rigid body, or 16 bodies, one per MANO
  joint, geoms of class "hand"), one mocap target per hand body and a weld of class
  "weld" between each hand body and its target. Gravity is overwritten per sequence.

  The contact and weld numbers below are the starting values that held a 118 g mug, a
  68 g apple, a 603 g mustard bottle and an 895 g drill within 5 mm / 5 deg in a probe
  on this project's machine (shared/notes/design-leads.md, "The hand in MuJoCo"): a box
  palm and 15 capsules welded to mocap targets, 1 mm of grasp penetration, 1 s still, a
  20 cm lift in 0.5 s, then 4 s of motion at up to 5 m/s^2 and +-45 deg. With MuJoCo's
  defaults all four dropped within 0.5 s, and so did every single change below made
  alone. The solver options were then re-measured for speed with the built-in hand
  (reports/replay_speed.md).
-->
<mujoco model="hpr_scene">
  <!-- balanceinertia: thin objects (scissors) can have principal moments at the edge of
       the triangle inequality after rounding; MuJoCo then fixes them minimally. -->
  <compiler angle="radian" autolimits="true" balanceinertia="true"/>

  <!--
    timestep 2 ms: the replay step (ReplayConfig can override it). Stiff welds and
      contacts (solref 5 ms) need timestep <= solref / 2, which 2 ms satisfies.
    gravity: placeholder; build_scene writes the sequence's own (hpr's world is y up).
    integrator Euler (MuJoCo's default): welds and contacts are constraints, which the
      solver treats implicitly anyway; the scene has no joint damping or actuators for
      an implicit integrator to help with. implicitfast held the same grasps but cost
      about 40 % more time per step here (86 vs 121 us, built-in hand on a YCB apple).
    cone elliptic: the friction cone is the true Coulomb cone, not a pyramid; holding
      an object by friction alone slips less with it.
    impratio 1000: makes friction constraints 1000x stiffer than normal ones relative
      to their impedance, so a held object does not creep. Slip of a held mug over 5 s:
      16 mm at impratio 1, 1.1 mm at 10, 0.1 mm at 100 (facts.md section 4). At 100 a
      held drill still rotated 6 deg without noslip iterations (design-leads.md); at
      1000 the built-in hand's grasps of an apple and a drill drifted as little
      without noslip (<= 2 mm, <= 1 deg over 13 s) as with noslip 3 at impratio 100.
    noslip_iterations 0: the noslip post-solve was the probe's fix for creep at impratio
      100; at impratio 1000 it is not needed, and it costs about 30 % of a step. Set it
      to 3 (and impratio 100) to reproduce the probe's configuration.
    multiccd: left on (MuJoCo 4's default): several contact points per convex pair.
      With it off a single-hull bottle rested on one point and dropped.
  -->
  <option timestep="0.002" gravity="0 -9.8 0" integrator="Euler"
          cone="elliptic" impratio="1000" noslip_iterations="0"/>

  <!--
    Weld torquescale (the 11th weld data number in MuJoCo 4; not settable in a default
    class, so kept here and copied onto every weld by build_scene): 10 makes the
    rotational part of each weld 10x stiffer than MuJoCo's default coupling, so a
    finger segment does not pivot about its target under the squeeze.
  -->
  <custom>
    <numeric name="hpr_weld_torquescale" data="10"/>
  </custom>

  <visual>
    <global offwidth="1280" offheight="960" azimuth="120" elevation="-20"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
    <!-- Objects are 5 to 30 cm: scale the force arrows and contact markers to that. -->
    <map znear="0.01" force="0.005"/>
    <scale contactwidth="0.03" contactheight="0.01" forcewidth="0.02" framelength="0.3" framewidth="0.03"/>
    <rgba contactpoint="0.9 0.2 0.2 1" contactforce="0.2 0.9 0.2 1"/>
  </visual>

  <default>
    <!--
      Contact classes. Hand geoms have contype 2 / conaffinity 1 and object geoms
      contype 1 / conaffinity 2: MuJoCo makes a contact when (contype_a & conaffinity_b)
      or (contype_b & conaffinity_a) is nonzero, so the hand touches the object but hand
      parts never touch each other (their hulls overlap at every joint), and the
      object's overlapping hulls never touch each other either.

      friction "2 0.005 0.0001": sliding coefficient 2 (skin on rigid objects measures
        0.5 to 1.0; 2 compensates for the few contact points a convex hull gives, which
        is what held objects in the probe; ObMan and DexGraspNet use 3); torsional and
        rolling as MuJoCo's defaults. MuJoCo takes the larger of the two geoms' values.
      condim 3: normal plus 2-D sliding friction. condim 4 or 6 (torsional, rolling)
        helped a little in the probe but were not needed with the values here.
      solref "0.005 1": contact time constant 5 ms (MuJoCo's default 20 ms), critically
        damped. A stiffer contact keeps grasp penetration near the 0.5 to 2 mm that a
        squeezing grasp needs; softer contacts let the object sink and slip.
      solimp: MuJoCo's default (0.9 0.95 0.001 0.5 2): impedance rises from 0.9 to 0.95
        over 1 mm of penetration.
      Grasps need 0.5 to 2 mm of hand-object penetration to squeeze at all (0 mm
      dropped); the squeeze force is then penetration times constraint stiffness, so
      read the net hand force on the object, not the squeeze, as the physical quantity.
    -->
    <default class="hand">
      <geom type="mesh" contype="2" conaffinity="1" condim="3" friction="2 0.005 0.0001"
            solref="0.005 1" solimp="0.9 0.95 0.001 0.5 2" group="1" rgba="0.86 0.68 0.56 0.9"/>
    </default>
    <default class="object">
      <geom type="mesh" contype="1" conaffinity="2" condim="3" friction="2 0.005 0.0001"
            solref="0.005 1" solimp="0.9 0.95 0.001 0.5 2" group="2" rgba="0.35 0.55 0.85 1"/>
    </default>
    <!--
      Welds between each hand body and its mocap target. MuJoCo's default weld
      (solref 0.02 1, solimp 0.9 0.95 0.001) is far too soft to hold an object: a 45 mm
      finger segment got 7 N/m at its tip. Time constant 5 ms, critically damped, and an
      impedance of 0.95 to 0.99 reached within 1 mm make the target pose nearly
      kinematic while staying a soft constraint the solver can satisfy.
    -->
    <default class="weld">
      <equality solref="0.005 1" solimp="0.95 0.99 0.001 0.5 2"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0 1.5 1" dir="0 -1 -0.6" directional="true" diffuse="0.6 0.6 0.6"/>
  </worldbody>
</mujoco>
