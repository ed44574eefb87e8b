"""Configuration of the refiner: every choice, with the paper's values as defaults.

The paper (Kumar, Vaidya, Huth, "Physically Plausible Pose Refinement using Fully
Differentiable Forces", CVPR 2021 workshop; ``shared/paper/``) fixes the energy
weights, F_max, the z schedule, the batch size, the number of sampled vertices and
the epoch count. Everything it leaves open is a field here with a documented default
(``paper`` marks the paper's values, ``hpr`` marks our choices). Load with
:func:`hpr.config.load_config`::

    cfg = load_config(RefineConfig, "refine.toml", ["schedule.epochs=50"])

TOML tables mirror the nested dataclasses (``[physics]``, ``[weights]``, ...).

Named presets (:data:`PRESETS`, ``--preset`` on the command line) are sets of such
overrides; ``paper`` is none (these defaults). ``physical`` learns forces that can carry
the object: the paper's mean of per-vertex forces bounded by 5 N cannot reach m g for
any object of the benchmark, so at the paper's settings the learned forces collapse to
about zero, while ``physical`` learns forces with a median cosine of 0.99 to the force
the motion needs and slightly better poses. ``contact`` adds hpr's fingertip contact
prior (:class:`AttractionConfig`) to ``physical``, for the best poses and contact maps on
both benchmarks (``reports/refine_quality.md``, ``reports/refine_diagnosis.md``); it is
:data:`DEFAULT_PRESET`, what hpr uses wherever no config is given. ``static`` adds
``schedule.shared_grasp`` to ``contact``: one object pose in the hand's frame for the
whole video, for static grasps (ContactPose's) whose object a pose estimator placed
worse than the hand (``--noise estimator``; ``reports/refine_diagnosis.md``,
"Estimator noise"), with ``schedule.pose_smoothing``, ``schedule.penetration_first``
and the object's deviation weight 10x lower (2e5), so that the less certain estimate
moves more. It is not the default because it glues the object to the hand, which is
wrong wherever the object moves in the hand (a pick-up, as in DexYCB).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal


@dataclass
class PhysicsConfig:
    """The physical model: contact probability, force decomposition, Newton's law.

    Attributes
    ----------
    f_max : float
        Upper bound of one vertex's normal force, newtons (paper: 5 N). Used with
        ``aggregate="mean"``.
    mu_s : float
        Static friction coefficient of skin on the object (hpr: 0.8; measured skin
        friction on dry plastics, wood and metal lies between about 0.5 and 1.0).
    p0 : float
        Contact probability at zero signed distance (hpr: 0.5, which makes the
        sigmoid symmetric about the surface).
    d_pen : float
        Penetration allowed before the hinge starts, metres (paper: 2 mm, the soft
        tissue deformation quoted from ContactOpt).
    units : {"si", "literal"}
        Finite-difference acceleration of the physics (and torque) term.
        ``"literal"`` is the paper's formula, x_t - 2 x_{t-1} + x_{t-2} with no time
        step (m x_ddot is then ~0 and the term asks the contact forces to cancel
        gravity); ``"si"`` divides by dt^2 so m x_ddot is in newtons and real
        accelerations count. Measured on the benchmark in ``reports/refine_quality.md``.
        The smoothness term always uses the per-frame form, which the paper's weight
        1e5 was tuned for.
    accel_point : {"com", "origin"}
        Which point's acceleration Newton's law uses: the object's centre of mass
        (hpr; physically right for a rotating object) or the origin of its frame (the
        paper's "translation vector").
    aggregate : {"mean", "area_sum"}
        Net contact force as the paper's mean over the sampled vertices, or as an
        area-weighted sum (each vertex's bound is ``max_pressure`` times its Voronoi
        area; the sampled sum is scaled by N / N_sampled).
    max_pressure : float
        Pascals; the per-vertex bound with ``aggregate="area_sum"`` (hpr: 1e5 Pa,
        about a firm fingertip press).
    torque : bool
        Add the torque analogue of the physics term (the paper tried it and dropped
        it). Its weight is ``weights.torque``.
    mass : float or None
        Object mass in kg; None takes the sequence's object mass.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"p0": "(0, 1)", "mass": "(0, inf)"}

    f_max: float = 5.0
    mu_s: float = 0.8
    p0: float = 0.5
    d_pen: float = 0.002
    units: Literal["si", "literal"] = "si"
    accel_point: Literal["com", "origin"] = "com"
    aggregate: Literal["mean", "area_sum"] = "mean"
    max_pressure: float = 1.0e5
    torque: bool = False
    mass: float | None = None


@dataclass
class WeightsConfig:
    """Energy weights (paper: 5e2, 3e-1, 50e6, 2e6, 1e5).

    The paper adds "analogous" hand terms for penetration, deviation and smoothness
    without weights of their own; hpr gives them the object's weights by default.
    ``torque`` is used only when ``physics.torque`` is on (hpr: the physics weight).
    ``rotation_smoothness`` penalises the per-frame angular acceleration (rad/frame^2)
    of object and hand; the paper has no such term (hpr default 0).
    ``attraction`` weighs hpr's fingertip contact prior (:class:`AttractionConfig`);
    the paper has none (default 0, off; the ``contact`` preset: 1e7).
    """

    physics: float = 5.0e2
    force_reg: float = 3.0e-1
    penetration: float = 50.0e6
    deviation: float = 2.0e6
    smoothness: float = 1.0e5
    hand_penetration: float = 50.0e6
    hand_deviation: float = 2.0e6
    hand_smoothness: float = 1.0e5
    torque: float = 5.0e2
    rotation_smoothness: float = 0.0
    attraction: float = 0.0


@dataclass
class AttractionConfig:
    """hpr's fingertip contact prior, used when ``weights.attraction > 0`` (not in the paper).

    The paper's only pull towards contact is the physics term through p_c, and it acts
    only while the forces are at their bound: once the object is carried, a fingertip
    that the pose estimate lifted off stays lifted. This term pulls each chosen hand
    segment whose closest vertex lies within ``reach`` of the object towards touching
    it (``target``): the idea of the attraction term of Hasson et al., "Learning joint
    reconstruction of hands and manipulated objects" (CVPR 2019), applied per segment,
    summed over segments and frames (:func:`hpr.refine.energy.attraction_term`).

    Attributes
    ----------
    reach : float
        Metres. Segments farther away are taken as not in contact and left alone
        (hpr: 15 mm).
    target : float
        Signed distance the pull stops at, metres (hpr: 0, touching).
    falloff : float
        Metres. The pull on a segment a gap g away from ``target`` has strength
        ``exp(-g / falloff)`` (0: constant, a plain hinge). hpr: 3 mm, about the lift
        that the paper's 10 % finger-pose noise gives a fingertip, so a fingertip lifted
        that much is pulled back while one that rests 5 to 8 mm away in truth (a thumb
        over a scissors handle, a finger above a bowl's rim) is pulled only weakly
        against the deviation term; a constant hinge pulled those too
        (measurements: ``reports/refine_quality.md``).
    segments : {"distal", "fingers"}
        Which segments (by each vertex's strongest skinning joint): the five distal
        ones (fingertips: the kinematic tree's leaves), or all fifteen finger segments.
        ``fingers`` can pull the middle phalanges onto the object where they do not
        touch it in truth (``reports/refine_quality.md``).
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"reach": "(0, inf)", "target": "any"}

    reach: float = 0.015
    target: float = 0.0
    falloff: float = 0.003
    segments: Literal["distal", "fingers"] = "distal"


@dataclass
class ForceNetConfig:
    """The force field: a 6-layer ELU MLP over (position, time).

    Inputs (hpr's encoding): the vertex position in the object frame, centred on the
    bounding-box centre and divided by the bounding radius (so in [-1, 1]); and the
    frame time scaled to [-1, 1] over the sequence. Outputs: the normal activation
    f_na (1) and the friction parameter f_sa (3, a vector in the world frame, so a
    constant upward friction is a constant output).

    Attributes
    ----------
    layers : int
        Linear layers (paper: 6), ELU between them.
    width : int
        Hidden width (hpr: 16). The MLP dominates the arithmetic (about 0.25 us per
        point forward + backward at 16 on 2 CPU cores, 0.5 us at 32); 16 is ample for
        a field that mostly saturates.
    normal_bias : float
        Initial bias of the normal activation f_na (hpr: 0, PyTorch's initialisation
        otherwise). Every vertex then starts at about sigmoid(normal_bias) of its
        bound: half of it at 0. With bounds that can carry the object
        (``physics.aggregate="area_sum"``) half the bound is far more than the
        object needs, and the quickest way down is to move the hand away, after
        which p_c and its gradient vanish; a negative bias (the ``physical`` preset:
        -4, 1.8 %) starts from small forces that grow to what the motion needs.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"layers": "[2, inf)", "width": "[1, inf)", "normal_bias": "any"}

    layers: int = 6
    width: int = 16
    normal_bias: float = 0.0


@dataclass
class ScheduleConfig:
    """Batches, sampling, annealing.

    Attributes
    ----------
    epochs : int
        Passes over the whole video (paper: 300).
    batch_frames : int
        Frames per optimisation step (paper: 40).
    object_samples : int
        Object vertices sampled per batch and used at every frame of it (paper:
        5000; all vertices if the mesh has fewer).
    hand_samples : int
        Hand vertices per batch for the hand's penetration and deviation terms; 0
        uses all (hpr; MANO has only 778).
    z_start, z_end : float
        Contact width z in metres, annealed logarithmically once per epoch (paper:
        30 mm to 2 mm).
    shuffle_batches : bool
        Visit the batches of an epoch in a random (seeded) order (hpr).
    shared_grasp : bool
        Before the first epoch, replace the object's per-frame poses (the epochs' start
        and the object deviation's anchor) by the hand's pose at each frame composed
        with the mean object pose in the hand's frame (:mod:`hpr.refine.shared_grasp`;
        hpr, off by default). For static grasps, whose object does not move in the
        hand, estimated by a pose estimator that places the object worse than the hand
        (``--noise estimator``); wrong where the object slides or turns in the hand.
        The hand's rotation is then also averaged with the object's estimate of it,
        each weighted by the other's frame-to-frame jitter.
    pose_smoothing : bool
        Before the first epoch (after ``shared_grasp``'s averages), smooth the hand's
        rotation and wrist (and, without ``shared_grasp``, the object's rotation and
        centre of mass) over time, each with the strength that generalised
        cross-validation picks for it (:mod:`hpr.geometry.smoothing`; hpr, off by
        default): it removes the frame-to-frame part of an estimator's error and
        leaves exact input nearly as it is.
    penetration_first : bool
        Before the first epoch (after the two above), move the shared finger pose to
        the nearest pose (in the hand deviation's sense) whose hand lies no deeper than
        ``physics.d_pen`` in the object, by L-BFGS with the global poses at the input's
        (:mod:`hpr.refine.penetration_first`; hpr, off by default; needs a shared
        finger pose). Adam's per-coefficient steps do not bring a deep fingertip out.
        With the calibrated noise on benchmark v2 it resolves the deep starts but lowers
        the mean MPJPE no further than slower global poses do
        (``reports/refine_diagnosis.md``, "Deep starts"); the ``static`` preset uses it,
        after the pose stages have moved the object.
    wall_escape : bool
        Before the first epoch (after the pose stages, before ``penetration_first``),
        take each finger that a thin wall of the object crosses (a bowl's rim, a
        scissors handle) off it, by the least-motion exit along the finger pose's
        directions that move that finger most and the rest of the hand least
        (:mod:`hpr.refine.wall_escape`; hpr, off by default; needs a shared finger
        pose). The penetration hinges leave such a wall where it is. ``hpr run`` uses
        it in the second refinement of a hand MuJoCo refused as too deep
        (:attr:`RefineConfig.retry_too_deep`), because the least-motion side of a
        wall is not always the true one: run first in every refinement it held 15
        of 16 grasps of benchmark v2's split 0 (calibrated noise) against 13, but 13
        of 16 on split 1 either way with MPJPE 0.15 mm worse, and it bends fingers
        on jittered input (``reports/refine_diagnosis.md``, "Thin walls").
    penetration_first_weight : float
        Weight of that stage's squared hinge against its deviation (hpr: 1e3). At frame 0
        on benchmark v2's split 0 (``benchmarks/contact_oracle.py --mode penetration``)
        1e3 and 1e4 leave 94.9 and 94.4 % of the initial MPJPE and improve 9 and 8 of
        the 16 grasps; 1e1 and 1e2 leave more.
    penetration_first_frames : int
        Frames, spread over the sequence, whose penetration that stage (and
        ``wall_escape``) removes (hpr: 4).
    penetration_first_moves : {"fingers", "object"}
        What that stage moves (hpr: ``"fingers"``). ``"object"``: one rigid motion of
        the object in the hand's frame, the fingers kept, for input whose object is
        less certain than its fingers (``--noise estimator``, where pushing the fingers
        out of a misplaced object raised their error from 2.7 to 3.7 mm on split 0;
        ``reports/refine_diagnosis.md``, "Estimator noise").
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "epochs": "[0, 1000000]",
        "batch_frames": "[1, inf)",
        "object_samples": "[1, inf)",
        "z_start": "(0, inf)",
        "z_end": "(0, inf)",
        "penetration_first_frames": "[1, inf)",
    }

    epochs: int = 300
    batch_frames: int = 40
    object_samples: int = 5000
    hand_samples: int = 0
    z_start: float = 0.030
    z_end: float = 0.002
    shuffle_batches: bool = True
    shared_grasp: bool = False
    pose_smoothing: bool = False
    wall_escape: bool = False
    penetration_first: bool = False
    penetration_first_weight: float = 1.0e3
    penetration_first_frames: int = 4
    penetration_first_moves: Literal["fingers", "object"] = "fingers"


@dataclass
class OptimConfig:
    """Adam learning rates per variable group (the paper gives none; hpr's choices).

    Object and hand poses are optimised as per-frame corrections of the initial
    ones: a translation (metres) and a rotation vector (radians) applied in the world
    frame. Finger pose is in the sequence's pose space (PCA coefficients or
    axis-angle radians). Adam moves a parameter by about its learning rate per step:
    a frame's pose is updated once per epoch (300 times), the shared finger pose at
    every step (3000 times), so the defaults allow about 3 cm and 0.3 rad of pose
    travel and 6 PCA units, far more than the errors to correct, while keeping the
    overshoot after a penetration is resolved (Adam's momentum) near 1 mm. Twice these
    rates refined worse and slower in development runs (the caches are rebuilt more often).

    Attributes
    ----------
    global_lr_switch_epoch : int
        From this epoch on (0: never), the four global pose rates (object and hand,
        translation and rotation) are multiplied by ``global_lr_factor`` (hpr; a
        staged schedule: below 1 the globals resolve penetration early at full rate
        and then stop absorbing corrections that the finger pose should make; above
        1, started slow, the fingers move first and the globals catch up later).
    global_lr_factor : float
        The factor, > 0 (1: no change).
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {"beta1": "[0, 1)", "beta2": "[0, 1)", "global_lr_factor": "(0, inf)"}

    lr_object_transl: float = 1.0e-4
    lr_object_rot: float = 1.0e-3
    lr_hand_transl: float = 1.0e-4
    lr_hand_rot: float = 1.0e-3
    lr_finger: float = 2.0e-3
    lr_force: float = 3.0e-3
    beta1: float = 0.9
    beta2: float = 0.999
    global_lr_switch_epoch: int = 0
    global_lr_factor: float = 1.0


@dataclass
class FastConfig:
    """Shortcuts of the fast path (ignored by ``reference`` mode).

    Attributes
    ----------
    p_tol : float
        Object vertices whose contact probability provably stays below this are
        skipped (no distance, no MLP). With p0 = 0.5 the cut-off distance is
        z * ln(1 / p_tol - 1) / 6 (0.77 z at the default 1e-2, 1.15 z at 1e-3); one
        skipped vertex changes the net force by at most
        F_max * p_tol * sqrt(1 + mu_s^2) / N_sampled. 1e-2 runs faster than 1e-3 and
        gave the same refined poses and contact maps to three decimals.
    margin : float
        Metres of relative hand-object motion (and hand deformation) tolerated before
        the cached distances of a batch's near vertices are refreshed; the candidate
        triangles (and the near-vertex list) are searched again after twice that.
    candidates : int
        Candidate triangles per near object vertex kept from a search (the nearest
        ones by exact distance; the closest triangle is provably among them then).
    step_candidates : int
        How many of those candidates (nearest first, re-sorted at every refresh) the
        optimisation steps test. All of them by default: testing only the nearest few
        is a little faster but moves a refinement away from the reference.
    linear_tolerance : float
        Metres. Frames of a batch whose object-in-hand poses agree to this share one
        exact distance evaluation, transferred to the other frames to first order (a
        static grasp is then one evaluation per vertex per batch). The transfer error
        is at most about tolerance^2 / (2 rho) for a vertex rho away from the hand
        (and never above twice the tolerance).
    exact_band : float
        Metres. Vertices this close to the hand (at a representative frame) get an
        exact evaluation at every frame instead of the transfer. Off (0) by default:
        the transfer error measured over whole runs near the hand was far below the
        penetration allowance, and the band costs a sizeable share of the run time.
    inside_radius : float
        Object vertices within this distance of a hand vertex always get an exact
        signed distance at a rebuild, so one deep inside the hand is never taken for
        a far one (a human hand is nowhere thicker than about 4 cm).
    sdf_cell, sdf_band : float
        Cell size and narrow band (metres) of the object's signed distance grid used
        for hand-to-object distances.
    exact_hand_penetration : bool
        The hand's penetration hinge takes exact distances to the object's triangles at
        the few hand vertices the grid selects (those that can be deeper than
        ``physics.d_pen``), instead of the grid's interpolated values. On by default:
        with the grid's values the fast path ends measurably away from the reference,
        with exact values it agrees with it (``reports/refine_speed.md``); a much finer
        grid also closes the gap but costs far more.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "p_tol": "(0, 1)",
        "candidates": "[1, inf)",
        "step_candidates": "[1, inf)",
        "sdf_cell": "(0, inf)",
    }

    p_tol: float = 1.0e-2
    margin: float = 0.003
    candidates: int = 8
    step_candidates: int = 8
    linear_tolerance: float = 2.0e-4
    exact_band: float = 0.0
    inside_radius: float = 0.02
    sdf_cell: float = 0.0015
    sdf_band: float = 0.02
    exact_hand_penetration: bool = True


@dataclass
class RefineConfig:
    """Everything :func:`hpr.refine.refine` needs besides the sequence and the seed.

    Attributes
    ----------
    per_frame_finger_pose : bool
        Optimise a finger pose per frame (dynamic grasps) instead of one shared by
        all frames (the paper, for ContactPose's static grasps).
    dtype : {"float32", "float64"}
        Arithmetic precision.
    reference : bool
        Faithful reference mode: exact distances of every sampled object vertex and
        every hand vertex at every frame (no grid, cache, cut-off or first-order
        transfer) and the force MLP on every sampled vertex. For checking the fast path.
    reference_search : {"bruteforce", "exact"}
        How the reference finds each point's closest triangle: against every triangle
        (default), or with the exact candidate search of
        :func:`hpr.geometry.distances.signed_distance`, which provably finds the same
        triangle, many times faster on an 8k-vertex object (for long reference runs).
    retry : tuple of str
        Simulation in the loop, made by ``hpr run`` (which validates every refinement
        in MuJoCo; the refiner itself does not read this): where MuJoCo simulates the
        refined sequence and does not hold it, refine once more from the same input
        with these ``key=value`` changes and keep that refinement if MuJoCo holds it.
        A refined hand that the validator refuses to simulate (it starts too deep
        inside the object) is not refined again. Empty (the paper): no second
        refinement. hpr's presets retry with a constant fingertip pull
        (``attraction.falloff=0``), which held grasps the default's weaker pull left
        to drop (``reports/refine_diagnosis.md``, "First-step kicks"); of the hands
        refused as too deep, none held at a second refinement ("Calibrated noise with
        the retry").
    retry_too_deep : tuple of str
        The same for a refined hand that the validator refuses to simulate because it
        starts too deep inside the object: refine once more from the same input with
        these changes, and keep that refinement if MuJoCo holds it. Empty (the
        paper): no second refinement. hpr's presets take the fingers off thin walls
        first (``schedule.wall_escape=true``), which a stronger pull cannot do
        (``reports/refine_diagnosis.md``, "Thin walls").
    """

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    weights: WeightsConfig = field(default_factory=WeightsConfig)
    attraction: AttractionConfig = field(default_factory=AttractionConfig)
    force: ForceNetConfig = field(default_factory=ForceNetConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    fast: FastConfig = field(default_factory=FastConfig)
    per_frame_finger_pose: bool = False
    dtype: Literal["float32", "float64"] = "float32"
    reference: bool = False
    reference_search: Literal["bruteforce", "exact"] = "bruteforce"
    retry: tuple[str, ...] = ()
    retry_too_deep: tuple[str, ...] = ()


#: Named override sets for :func:`preset_config` and ``--preset``. ``paper``: the
#: defaults. ``physical``: contact forces summed over the vertices' areas (each bounded
#: by ``max_pressure``) instead of the paper's mean, the contact width annealed to 5 mm
#: instead of 2 mm, and forces that start small (``force.normal_bias``). ``contact``:
#: ``physical`` plus hpr's fingertip contact prior (:class:`AttractionConfig`). Why and
#: what each part does, measured on the benchmark: ``reports/refine_quality.md``. In
#: short: the paper's mean cannot carry any benchmark object, so its forces collapse to
#: about zero; the area sum alone collapses as z reaches 2 mm, where only the few
#: vertices still inside the hand keep any p_c; without the small start a toy lift
#: pushed the hand away from the box (tests/test_refine_refiner.py). Once the forces
#: carry the object nothing in the paper's energy asks a lifted fingertip to come
#: back; the prior does. The measurements of each preset: ``reports/refine_quality.md``.
_PHYSICAL = ("physics.aggregate=area_sum", "schedule.z_end=0.005", "force.normal_bias=-4")
#: hpr run's second refinement where MuJoCo drops the first (:attr:`RefineConfig.retry`).
_RETRY = "retry=attraction.falloff=0"
#: ... and where the validator refuses the first as too deep (:attr:`RefineConfig.retry_too_deep`).
_RETRY_TOO_DEEP = "retry_too_deep=schedule.wall_escape=true"
PRESETS: dict[str, tuple[str, ...]] = {
    "paper": (),
    "physical": _PHYSICAL,
    # The smoothing leaves noise-free trajectories exactly as they are (paper and
    # calibrated noise) and removes most of per-frame noise (reports/refine_quality.md).
    "contact": _PHYSICAL + ("weights.attraction=1e7", "schedule.pose_smoothing=true", _RETRY, _RETRY_TOO_DEEP),
    # contact, plus one object pose in the hand's frame fused with the hand's, the hand
    # taken out of the object first, and an object deviation ten times weaker than the
    # hand's: for static grasps from an estimator that places the object worse than the
    # hand (reports/refine_diagnosis.md, "Estimator noise").
    "static": _PHYSICAL
    + ("weights.attraction=1e7", "schedule.shared_grasp=true", "schedule.pose_smoothing=true")
    + ("schedule.penetration_first=true", "weights.deviation=2e5", _RETRY, _RETRY_TOO_DEEP),
}


def retry_config(config: RefineConfig, *, too_deep: bool = False) -> RefineConfig | None:
    """The settings of ``hpr run``'s second refinement (:attr:`RefineConfig.retry`, or
    with ``too_deep`` :attr:`RefineConfig.retry_too_deep`, applied to ``config``), or
    None where it has no such retry. A bad key raises HprError."""
    from hpr.config import apply_overrides

    changes = config.retry_too_deep if too_deep else config.retry
    return apply_overrides(config, changes) if changes else None


def preset_overrides(name: str | None, prefix: str = "") -> list[str]:
    """The ``key=value`` overrides of preset ``name`` (None: none), keys prefixed by ``prefix``."""
    from hpr.errors import HprError

    if name is None:
        return []
    if name not in PRESETS:
        raise HprError(f"unknown refiner preset '{name}' (known: {', '.join(PRESETS)})")
    return [prefix + item for item in PRESETS[name]]


def preset_config(name: str) -> RefineConfig:
    """The :class:`RefineConfig` of preset ``name`` (a key of :data:`PRESETS`)."""
    from hpr.config import apply_overrides

    return apply_overrides(RefineConfig(), preset_overrides(name))


#: The preset hpr uses when none is named: on the command line (``--preset``) and in
#: Python wherever a config is left out (:class:`~hpr.refine.Refiner`,
#: :func:`hpr.evaluate.evaluate_dataset`, :class:`hpr.pipeline.RunConfig`). The best
#: measured (README, "Results"); :class:`RefineConfig` itself keeps the paper's values,
#: which ``paper`` names.
DEFAULT_PRESET = "contact"


def default_config() -> RefineConfig:
    """The :class:`RefineConfig` of :data:`DEFAULT_PRESET`."""
    return preset_config(DEFAULT_PRESET)
