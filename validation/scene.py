"""Build the MuJoCo scene of one sequence: object hulls, hand parts, mocap welds.

The scene starts from ``mjcf_templates/scene.xml`` (solver options and documented
contact defaults) and adds, with MuJoCo's ``MjSpec``:

- the object: a free body whose geoms are the CoACD hulls of the object mesh
  (:mod:`validation.decomposition`), with mass, centre of mass and inertia set from
  the true mesh (:class:`hpr.objects.ObjectMesh`) because overlapping hulls have the
  wrong volume;
- the hand, in one of two modes:

  * ``"articulated"``: 16 dynamic bodies, one per MANO joint, each with a free joint
    and its part's convex pieces (:mod:`validation.hand_parts`), each welded to a
    mocap target that follows that joint's world frame per frame;
  * ``"rigid"``: one dynamic body holding every part at the sequence's finger pose,
    welded to one mocap target at the wrist frame. Exact for static grasps (one finger
    pose for the whole sequence, as in ContactPose) and much faster (1 weld instead
    of 16); it cannot follow a changing finger pose.

  ``"auto"`` (the default) picks rigid for a shared finger pose, articulated for
  a per-frame one. Hand bodies are gravity-compensated (a real arm carries the hand)
  and never collide with each other (contype/conaffinity in the template).

Mocap bodies cannot push: they have no velocity degrees of freedom, so pads on them
squeeze but cannot lift; dynamic bodies welded to mocap targets can (MuJoCo's
modelling guide).
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np

from hpr.dependencies import check_dependencies
from hpr.errors import HprError
from hpr.geometry.rotations import axis_angle_to_matrix_np, matrix_to_quat_wxyz_np
from hpr.hand.model import HandModel
from validation.hand_parts import HandPart, build_hand_parts, pose_hand

TEMPLATE_NAME = "scene.xml"


@dataclass
class SceneConfig:
    """How a scene is built. Defaults are the measured ones (reports/replay_speed.md).

    Attributes
    ----------
    hand_mode : {"auto", "rigid", "articulated"}
        ``"auto"``: rigid for a shared finger pose, articulated when it varies per frame.
    timestep : float
        Simulation step written into the scene, seconds (2 ms).
    coacd_threshold : float
        CoACD concavity threshold for the object (0.05: CoACD's default; hulls then
        deviate up to about 8 mm from a YCB scan, see ``collision_fidelity_mm``).
    coacd_max_hull_vertices : int
        Hard cap on the vertices of each convex hull (object and hand); 0: none.
        A fixed cap of 64 cut up to 3 mm into a YCB apple's hulls and 9 mm into the
        built-in hand's palm, more than a grasp's 1 mm squeeze, so none by default.
    hull_tolerance : float
        Each hull (object and hand) is simplified to the fewest vertices that cut at
        most this far into it, metres (0.5 mm: half the typical grasp penetration).
        Replay speed depends on the number of contacts far more than on hull vertices.
    coacd_seed : int
    coacd_preview : bool
        Faster, coarser CoACD search (fidelity reported like any other).
    cache_dir : str
        CoACD cache folder; empty: ``$HPR_CACHE_DIR/coacd`` or ``~/.cache/hpr/coacd``.
    hand_split_tolerance : float
        A hand part whose hull bulges more than this outside the skin (metres) is split.
    hand_max_pieces : int
        Most convex pieces per hand part.
    hand_density : float
        kg/m^3 for hand-part masses (water, like soft tissue). The welds, not the
        mass, set how the hand moves; mass only scales constraint forces.
    hand_gravity_compensation : bool
        Cancel gravity on the hand bodies (as an arm would), so the welds do not sag.
    reference_frame : int
        Frame whose finger pose shapes the hand parts.
    template : str
        Path of an alternative MJCF template; empty: the packaged ``scene.xml``.
    """

    #: Ranges of the numbers that are not [0, inf) (hpr.config.check_ranges).
    RANGES: ClassVar[dict[str, str]] = {
        "timestep": "(0, inf)",
        "coacd_threshold": "(0, 1]",
        "hand_max_pieces": "[1, inf)",
        "hand_density": "(0, inf)",
    }

    hand_mode: Literal["auto", "rigid", "articulated"] = "auto"
    timestep: float = 0.002
    coacd_threshold: float = 0.05
    coacd_max_hull_vertices: int = 0
    hull_tolerance: float = 0.0005
    coacd_seed: int = 0
    coacd_preview: bool = False
    cache_dir: str = ""
    hand_split_tolerance: float = 0.003
    hand_max_pieces: int = 4
    hand_density: float = 1000.0
    hand_gravity_compensation: bool = True
    reference_frame: int = 0
    template: str = ""


@dataclass
class Scene:
    """A compiled scene plus the bookkeeping replay needs.

    Attributes
    ----------
    model : mujoco.MjModel
    spec : mujoco.MjSpec
        The spec it was compiled from (edit and recompile for variations).
    config : SceneConfig
    mode : {"rigid", "articulated"}
        The hand mode actually used.
    hand : HandModel
    object_body_id : int
    object_geom_ids : (k,) int
    object_qpos_adr, object_dof_adr : int
        Addresses of the object's free joint in qpos (7) and qvel (6).
    object_com_local : (3,) float
        Centre of mass in the object frame, metres.
    hand_body_ids : (H,) int
    hand_body_names : list of str
    hand_geom_ids : (g,) int
    hand_qpos_adr, hand_dof_adr : (H,) int
    mocap_ids : (H,) int
        Row of each hand body's target in ``data.mocap_pos`` / ``data.mocap_quat``.
    body_joints : list of list of int
        MANO joints each hand body carries (rigid: all parts' joints in one list).
    body_frame_joint : (H,) int
        The MANO joint whose world frame each hand body's target follows
        (articulated: its own joint; rigid: 0, the wrist).
    joint_offsets : (16, 4, 4) float
        Each MANO joint's frame in the frame of the body that carries it
        (identity in articulated mode; constant offsets from the wrist in rigid mode).
    joint_body : (16,) int
        Index into ``hand_body_ids`` of the body that carries each joint, -1 if none.
    parts : list of HandPart
    object_hulls : list of ((n, 3) float, (m, 3) int)
    object_fidelity_m : float
        How far the object's hulls reach outside its mesh (metres).
    object_fidelity_p95_m : float
    object_undercut_m : float
        How far the object's surface lies inside its (vertex-capped) hulls, at most (metres).
    hand_fidelity_m : float
        Largest bulge of a hand hull outside the skin (metres).
    hand_undercut_m : float
        Largest distance of a hand vertex outside its part's hulls (metres).
    decomposition_method : str
    """

    model: object
    spec: object
    config: SceneConfig
    mode: str
    hand: HandModel
    object_body_id: int
    object_geom_ids: np.ndarray
    object_qpos_adr: int
    object_dof_adr: int
    object_com_local: np.ndarray
    hand_body_ids: np.ndarray
    hand_body_names: list[str]
    hand_geom_ids: np.ndarray
    hand_qpos_adr: np.ndarray
    hand_dof_adr: np.ndarray
    mocap_ids: np.ndarray
    body_joints: list[list[int]]
    body_frame_joint: np.ndarray
    joint_offsets: np.ndarray
    joint_body: np.ndarray
    parts: list[HandPart]
    object_hulls: list = field(default_factory=list)
    object_fidelity_m: float = float("nan")
    object_fidelity_p95_m: float = float("nan")
    object_undercut_m: float = float("nan")
    hand_fidelity_m: float = float("nan")
    hand_undercut_m: float = float("nan")
    decomposition_method: str = ""
    #: Compiled copies with hull-pair culling (validation.pair_filter), by margin and pairs.
    culled_models: dict = field(default_factory=dict, repr=False)

    def make_data(self):
        """A fresh ``mujoco.MjData`` at the scene's initial state (frame 0)."""
        import mujoco

        data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, data)
        return data

    def save_xml(self, path: str | Path) -> Path:
        """Write a standalone ``scene.xml`` (meshes inline), atomically.

        ``mujoco.MjModel.from_xml_path(path)`` loads it, and
        ``python -m mujoco.viewer --mjcf path`` shows it at frame 0. MJCF keeps about
        6 significant digits, so the arrays in this object, not the file, are the
        reference.
        """
        from hpr.io import write_text_atomic

        return write_text_atomic(path, self.spec.to_xml())


def template_text(template: str | Path = "") -> str:
    """The MJCF template: ``template`` if given, else the packaged ``scene.xml``."""
    if template:
        path = Path(template)
        try:
            return path.read_text()
        except OSError as exc:
            raise HprError(f"scene template {path} cannot be read ({exc.strerror or exc})") from None
    try:
        return importlib.resources.files("mjcf_templates").joinpath(TEMPLATE_NAME).read_text()
    except (NotADirectoryError, FileNotFoundError, TypeError, ModuleNotFoundError):
        # Editable installs put a path hook into namespace packages' __path__, which
        # importlib.resources cannot read on Python 3.11: look in the real folders.
        import mjcf_templates

        for folder in mjcf_templates.__path__:
            candidate = Path(folder) / TEMPLATE_NAME
            if candidate.is_file():
                return candidate.read_text()
    raise HprError(f"the packaged MJCF template {TEMPLATE_NAME} is missing (broken install?)")


def resolve_mode(config: SceneConfig, sequence) -> str:
    """The hand mode for a sequence: the config's, or auto's choice."""
    if config.hand_mode == "auto":
        return "articulated" if _finger_pose_varies(sequence) else "rigid"
    if config.hand_mode not in ("rigid", "articulated"):
        raise HprError(f"scene.hand_mode must be 'auto', 'rigid' or 'articulated', not {config.hand_mode!r}")
    return config.hand_mode


def _finger_pose_varies(sequence) -> bool:
    if not sequence.per_frame_pose:
        return False
    pose = sequence.hand_pose
    return bool(np.ptp(pose, axis=0).max() > 1e-9)


def build_scene(sequence, hand: HandModel, config: SceneConfig | None = None, *, posed=None) -> Scene:
    """Build and compile the scene of one sequence at its frame 0.

    Parameters
    ----------
    sequence : hpr.data.Sequence
        Object mesh and mass properties, hand and object poses, gravity.
    hand : HandModel
        The hand model the sequence's poses are for.
    config : SceneConfig, optional
    posed : PosedHandFrames, optional
        The hand layer's output for every frame, if already computed.

    Returns
    -------
    Scene

    Raises
    ------
    HprError
        Degenerate object mesh or mass properties, unusable hand, bad config.
    """
    check_dependencies()  # an unsupported MuJoCo fails here in one line, not mid-replay
    import mujoco

    from validation.decomposition import decompose

    config = config or SceneConfig()
    if not (0 < config.timestep <= 0.01):
        raise HprError(f"scene.timestep must be in (0, 0.01] s, not {config.timestep}")
    mode = resolve_mode(config, sequence)
    obj = sequence.object
    where = f"object '{obj.name}' of sequence '{sequence.name}'"
    _check_mass_properties(obj, where)
    dec = decompose(
        obj.vertices,
        obj.faces,
        threshold=config.coacd_threshold,
        max_hull_vertices=config.coacd_max_hull_vertices,
        seed=config.coacd_seed,
        cache_dir=config.cache_dir or None,
        preview=config.coacd_preview,
        hull_tolerance=config.hull_tolerance,
        where=where,
    )

    ref = int(config.reference_frame)
    if not 0 <= ref < sequence.num_frames:
        raise HprError(f"scene.reference_frame {ref} is outside 0..{sequence.num_frames - 1}")
    posed = posed if posed is not None else pose_hand(hand, sequence)
    parts = build_hand_parts(
        hand,
        posed.vertices[ref],
        posed.joint_frames[ref],
        tolerance=config.hand_split_tolerance,
        max_pieces=config.hand_max_pieces,
        max_hull_vertices=config.coacd_max_hull_vertices,
        hull_tolerance=config.hull_tolerance,
    )

    try:
        spec = mujoco.MjSpec.from_string(template_text(config.template))
    except ValueError as exc:
        raise HprError(f"scene template is not valid MJCF ({exc})") from None
    spec.modelname = f"hpr_{_safe(sequence.name)}"
    spec.option.timestep = float(config.timestep)
    spec.option.gravity = np.asarray(sequence.gravity, dtype=np.float64)
    torquescale = _template_numeric(spec, "hpr_weld_torquescale", 1.0)

    # ------------------------------------------------------------ object body
    obj_class = _default(spec, "object")
    rot0 = axis_angle_to_matrix_np(sequence.object_rotvec[0])
    body = spec.worldbody.add_body(name="object", pos=sequence.object_transl[0], quat=matrix_to_quat_wxyz_np(rot0))
    body.add_freejoint(name="object_free")
    for i, (hv, hf) in enumerate(dec.hulls):
        mesh = spec.add_mesh(name=f"object_hull_{i}")
        mesh.uservert = hv.ravel()
        mesh.userface = hf.ravel().astype(np.int32)
        mesh.maxhullvert = _maxhullvert(config)
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
        body.add_geom(obj_class, name=f"object_geom_{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"object_hull_{i}")
    inertia = np.asarray(obj.inertia, dtype=np.float64)
    body.explicitinertial = True
    body.mass = float(obj.mass)
    body.ipos = np.asarray(obj.center_of_mass, dtype=np.float64)
    body.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]

    # -------------------------------------------------------------- hand bodies
    frames0 = posed.joint_frames[0]
    hand_class = _default(spec, "hand")
    weld_class = _default(spec, "weld")
    joint_offsets = np.tile(np.eye(4), (16, 1, 1))
    joint_body = np.full(16, -1, dtype=np.int64)
    groups: list[tuple[str, int, list[HandPart]]] = []
    if mode == "rigid":
        groups.append(("hand", 0, parts))
        wrist_inv = np.linalg.inv(posed.joint_frames[ref, 0])
        for j in range(16):
            joint_offsets[j] = wrist_inv @ posed.joint_frames[ref, j]
            joint_body[j] = 0
    else:
        for part in parts:
            joint_body[part.joint] = len(groups)
            groups.append((f"hand_{part.name}", part.joint, [part]))

    body_names, body_joints, frame_joint = [], [], []
    for name, frame_j, members in groups:
        pose0 = frames0[frame_j]
        quat0 = matrix_to_quat_wxyz_np(pose0[:3, :3])
        target = spec.worldbody.add_body(name=f"target_{name}", mocap=True, pos=pose0[:3, 3], quat=quat0)
        del target  # referenced by name in the weld
        hb = spec.worldbody.add_body(name=name, pos=pose0[:3, 3], quat=quat0)
        hb.add_freejoint(name=f"{name}_free")
        if config.hand_gravity_compensation:
            hb.gravcomp = 1.0
        pieces_body = []
        for part in members:
            off = joint_offsets[part.joint] if mode == "rigid" else np.eye(4)
            for k, (pv, pf) in enumerate(part.pieces):
                local = pv @ off[:3, :3].T + off[:3, 3]
                mname = f"{name}_{part.name}_{k}" if mode == "rigid" else f"{name}_{k}"
                mesh = spec.add_mesh(name=mname)
                mesh.uservert = local.ravel()
                mesh.userface = pf.ravel().astype(np.int32)
                mesh.maxhullvert = _maxhullvert(config)
                mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
                hb.add_geom(hand_class, name=f"geom_{mname}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mname)
                pieces_body.append((local, pf))
        mass, com, inert = _convex_mass_properties(pieces_body, config.hand_density)
        hb.explicitinertial = True
        hb.mass = mass
        hb.ipos = com
        hb.fullinertia = [inert[0, 0], inert[1, 1], inert[2, 2], inert[0, 1], inert[0, 2], inert[1, 2]]
        weld = spec.add_equality(weld_class, name=f"weld_{name}")
        weld.type = mujoco.mjtEq.mjEQ_WELD
        weld.objtype = mujoco.mjtObj.mjOBJ_BODY
        weld.name1 = f"target_{name}"
        weld.name2 = name
        # anchor 0 and identity relpose: the body sits exactly on its target
        # (MjSpec's default anchor is (0, 1, 0)).
        weld.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, torquescale, 0], dtype=np.float64)
        body_names.append(name)
        body_joints.append([p.joint for p in members])
        frame_joint.append(frame_j)

    try:
        model = spec.compile()
    except ValueError as exc:
        raise HprError(f"MuJoCo could not compile the scene of sequence '{sequence.name}' ({exc})") from None

    oid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    hand_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in body_names])
    hand_geoms = np.flatnonzero(np.isin(model.geom_bodyid, hand_ids))
    obj_geoms = np.flatnonzero(model.geom_bodyid == oid)
    jadr = model.body_jntadr
    mocap = np.array(
        [model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"target_{n}")] for n in body_names]
    )
    return Scene(
        model=model,
        spec=spec,
        config=config,
        mode=mode,
        hand=hand,
        object_body_id=int(oid),
        object_geom_ids=obj_geoms,
        object_qpos_adr=int(model.jnt_qposadr[jadr[oid]]),
        object_dof_adr=int(model.jnt_dofadr[jadr[oid]]),
        object_com_local=np.asarray(obj.center_of_mass, dtype=np.float64).copy(),
        hand_body_ids=hand_ids,
        hand_body_names=body_names,
        hand_geom_ids=hand_geoms,
        hand_qpos_adr=np.array([model.jnt_qposadr[jadr[b]] for b in hand_ids]),
        hand_dof_adr=np.array([model.jnt_dofadr[jadr[b]] for b in hand_ids]),
        mocap_ids=mocap,
        body_joints=body_joints,
        body_frame_joint=np.array(frame_joint),
        joint_offsets=joint_offsets,
        joint_body=joint_body,
        parts=parts,
        object_hulls=dec.hulls,
        object_fidelity_m=dec.fidelity_max_m,
        object_fidelity_p95_m=dec.fidelity_p95_m,
        object_undercut_m=dec.undercut_max_m,
        hand_fidelity_m=float(max((p.bulge_m for p in parts), default=float("nan"))),
        hand_undercut_m=float(max((p.undercut_m for p in parts), default=float("nan"))),
        decomposition_method=dec.method,
    )


def _maxhullvert(config: SceneConfig) -> int:
    """MuJoCo's cap on a mesh's hull vertices: the config's, -1 (none) for 0."""
    cap = int(config.coacd_max_hull_vertices)
    return cap if cap > 0 else -1


def _check_mass_properties(obj, where: str) -> None:
    if not (np.isfinite(obj.mass) and obj.mass > 0):
        raise HprError(f"{where}: mass must be positive, not {obj.mass}")
    com = np.asarray(obj.center_of_mass, dtype=np.float64)
    inertia = np.asarray(obj.inertia, dtype=np.float64)
    if com.shape != (3,) or inertia.shape != (3, 3) or not (np.all(np.isfinite(com)) and np.all(np.isfinite(inertia))):
        raise HprError(f"{where}: centre of mass or inertia is missing or non-finite")
    eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if eig.min() <= 0:
        raise HprError(f"{where}: inertia is not positive definite (degenerate mesh?), eigenvalues {eig.tolist()}")


def _convex_mass_properties(pieces, density: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia (about the COM) of a union of convex pieces.

    Pieces overlap only slightly at hand joints; summing them is accurate enough for
    bodies whose motion the welds dictate.
    """
    import trimesh

    mass, first = 0.0, np.zeros(3)
    items = []
    for verts, faces in pieces:
        tm = trimesh.Trimesh(verts, faces, process=False)
        vol = abs(float(tm.volume))
        if vol < 1e-12:
            continue
        m = density * vol
        com = np.asarray(tm.center_mass)
        items.append((m, com, np.asarray(tm.moment_inertia) * density * (1 if tm.volume > 0 else -1)))
        mass += m
        first += m * com
    if mass <= 0:
        # No volume at all (cannot happen for qhull output, kept as a guard): a 1 g point.
        return 1e-3, np.zeros(3), np.eye(3) * 1e-8
    com = first / mass
    total = np.zeros((3, 3))
    for m, c, inertia in items:
        d = c - com
        total += inertia + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    # Tiny parts can round below MuJoCo's minimum inertia: keep them positive definite.
    total += np.eye(3) * 1e-10
    return float(mass), com, total


def _default(spec, name: str):
    d = spec.find_default(name)
    if d is None:
        raise HprError(f"scene template lacks the default class '{name}'")
    return d


def _template_numeric(spec, name: str, fallback: float) -> float:
    for numeric in spec.numerics:
        if numeric.name == name:
            return float(np.asarray(numeric.data)[0])
    return fallback


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in str(name)) or "sequence"
