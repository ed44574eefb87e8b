<!--
  hpr's MuJoCo scene template (MuJoCo >= 4.0.1).

  validation/scene.py loads this file with mujoco.MjSpec.from_string and adds, in code:
  the object (a free body of CoACD convex hulls, class "object", mass and inertia set
  explicitly from the true mesh), the hand (one rigid body, or 16 bodies, one per MANO
  joint, geoms of class "hand"), one mocap target per hand body and a weld of class
  "weld" between each hand body and its target. Gravity is overwritten per sequence.

  Every number below is a starting value that held a 118 g mug, a 68 g apple, a 603 g
  mustard bottle and an 895 g drill within 5 mm / 5 deg in a probe on this project's
  machine (shared/notes/design-leads.md, "The hand in MuJoCo"): a box palm and 15
  capsules welded to mocap targets, 1 mm of grasp penetration, 1 s still, a 20 cm lift
  in 0.5 s, then 4 s of motion at up to 5 m/s^2 and +-45 deg. With MuJoCo's defaults
  all four dropped within 0.5 s, and so did every single change below made alone.
-->
<mujoco model="hpr_scene">
  <!-- balanceinertia: thin objects (scissors) can have principal moments at the edge of
       the triangle inequality after rounding; MuJoCo then fixes them minimally. -->
  <compiler angle="radian" autolimits="true" balanceinertia="true"/>

  <!--
    timestep 2 ms: the replay step (ReplayConfig can override it). Stiff welds and
      contacts (solref 5 ms) need timestep <= solref / 2, which 2 ms satisfies.
    gravity: placeholder; build_scene writes the sequence's own (hpr's world is y up).
    integrator implicitfast: damps the stiff weld springs implicitly, which keeps the
      welded hand from ringing at 2 ms (Euler is MuJoCo's default).
    cone elliptic: the friction cone is the true Coulomb cone, not a pyramid; holding
      an object by friction alone slips less with it.
    impratio 100: makes friction constraints 100x stiffer than normal ones relative to
      their impedance. Slip of a held mug over 5 s: 16 mm at impratio 1, 1.1 mm at 10,
      0.1 mm at 100 (facts.md section 4).
    noslip_iterations 3: a post-solve that removes residual tangential slip. It costs
      throughput (41k -> 27k steps/s with 5 iterations) but without it a held drill
      rotated 6 deg over the probe; 3 held all four objects.
    multiccd: left on (MuJoCo 4's default): several contact points per convex pair.
      With it off a single-hull bottle rested on one point and dropped.
  -->
  <option timestep="0.002" gravity="0 -9.8 0" integrator="implicitfast"
          cone="elliptic" impratio="100" noslip_iterations="3"/>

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
