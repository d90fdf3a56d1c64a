"""MuJoCo model of the precision peg-in-hole cell (docs/method.md §1–2, docs/simulator.md).

Construction (docs/simulator.md, "Hole and peg construction", "Contact parameters", "Suction cup and
drive" say why each choice):

* **Hole** — MuJoCo collides a mesh as its convex hull, so the hole is built from convex pieces
  around the opening. Per side one static body holds ONE convex prism (lower wall + 45° chamfer,
  cross-section: inner face, chamfer face, top, outer face; a separate chamfer box would leave a
  ledge that costs 8 N at f = −0.03 mm) and a thin stiff top face set back by the chamfer. A stiff
  floor closes the hole. Pieces run past the polygon's vertices so the corners close outside.
* **Fit amount** — f = d_hole − d_peg. The peg is nominal; the hole is the peg's polygon scaled by
  d_hole/d_peg. Since every side's piece is identical for every f, a fit amount is a per-side shift
  of the side body along its outward normal (:func:`set_fit_amount`): no recompilation, so an env slot
  can be given a new fit amount on reset.
* **Peg** — one convex mesh prism (optionally bulged or tapered, paper G8).
* **Edge breaks** — real machined edges are never mathematically sharp: deburring leaves an "edge
  of undefined shape" (ISO 13715, Annex B; its form is free inside the dimensioned zone, its recommended
  sizes run −0.02/−0.05/−0.1/−0.3 mm), tens of µm (``GeometryConfig.peg_edge_break`` /
  ``hole_edge_break``, default 30 µm). The peg's bottom edge is rounded to that radius, as
  brushing or tumbling leaves an external edge (:data:`PEG_BREAK_FACETS` flat facets; the peg
  mesh stays one convex prism: its bottom rings are the polygon inset, :meth:`Polygon.inset`). A
  hole without a chamfer gets a 45° break, as a countersink deburrs a hole, as its edge in the same
  one-piece side prism, under a stiff top face thinned to half the break
  (:attr:`GeometryConfig.top_face_depth`). Without them an interference peg on a no-chamfer hole
  (paper G7) stands on the sharp rim until F_z trips 5 N (``fitrl physics --chamfer-mm 0
  --edge-break-mm 0``).
* **Suction cup** — the flange frame O_R sits at the peg top; a jointless F/T body fixed in the
  world carries the F/T site; the peg hangs from it on 3 slide + 3 hinge joints (pivot at O_R), each
  a position actuator (kp = cup stiffness, kv ≈ critical). The actuator targets are the commanded
  flange pose. (A mocap flange would kill friction: mocap bodies have no velocity.)
* **Cameras** — two orthogonal side cameras at the hole mouth, fovy set for the configured px/mm.

Examples:
    >>> from fitrl.envs.config import SimConfig
    >>> cell = build_cell(SimConfig())
    >>> set_fit_amount(cell.model, cell, -0.03e-3)
    >>> cell.model.nu
    6
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from fitrl.envs.config import SimConfig, check_fit_amount
from fitrl.envs.geometry import Polygon, make_cross_section

JOINT_NAMES = ("cup_x", "cup_y", "cup_z", "cup_rx", "cup_ry", "cup_rz")
EDGE_EXTENSION = 3e-3  # pieces run this far past each vertex
#: The peg's edge break is a rounded edge (radius = the break) made of this many flat facets, with
#: vertices at 0°, 45°, 90° of the arc: facets at 22.5° and 67.5°. No facet may be parallel to the
#: hole's 45° chamfer: two parallel 45° faces meeting give MuJoCo a face patch (twice the contacts of
#: an edge on a face) and the entry jams at 5 N for f ≤ −0.02 mm (measured with 1 and 3 facets).
PEG_BREAK_FACETS = 2


@dataclass
class CellModel:
    """A compiled cell plus the handles the simulator needs."""

    model: mujoco.MjModel
    polygon: Polygon
    side_body_ids: np.ndarray  # [k] static bodies, one per hole side
    side_normals: np.ndarray  # [k, 2] outward normals
    side_apothems: np.ndarray  # [k] peg apothems (m)
    peg_body_id: int
    peg_geom_id: int
    hole_geom_ids: np.ndarray
    ft_site_id: int
    peg_bottom_site_id: int
    pivot_height: float  # O_R above the hole mouth in the zero pose (= peg height)
    config: SimConfig

    @property
    def peg_mass(self) -> float:
        return float(self.model.body_mass[self.peg_body_id])


def _fmt(a) -> str:
    return " ".join(f"{x:.9g}" for x in np.asarray(a, dtype=np.float64).ravel())


def _peg_vertices(poly: Polygon, height: float, deform: str, size: float, edge_break: float = 0.0) -> np.ndarray:
    """Peg mesh in its body frame (pivot at the top centre, bottom at z = −height).

    ``edge_break`` > 0: the bottom edge rounded to that radius, :data:`PEG_BREAK_FACETS` facets: ring
    j at height b·(1 − cos φ_j) above the bottom is the polygon inset by b·(1 − sin φ_j), φ_j from
    0 to 90°; the full section starts ``edge_break`` above the bottom.
    """
    v2 = poly.vertices
    r = 0.5 * poly.circumscribed_diameter

    def ring(z: float, grow: float, verts: np.ndarray = v2) -> np.ndarray:
        s = 1.0 + grow / r
        return np.column_stack([verts * s, np.full(len(verts), z)])

    if deform == "bulge":  # widest at mid-height by `size` (radial)
        profile = [(-height, 0.0), (-0.5 * height, size), (0.0, 0.0)]
    elif deform == "taper":  # top wider than the bottom by `size` (radial): tightens with depth
        profile = [(-height, 0.0), (0.0, size)]
    else:
        profile = [(-height, 0.0), (0.0, 0.0)]
    if edge_break > 0:
        zs, gs = [z for z, _ in profile], [g for _, g in profile]
        rings = []
        for phi in np.linspace(0.0, 0.5 * np.pi, PEG_BREAK_FACETS + 1):
            z = -height + edge_break * (1.0 - np.cos(phi))
            rings.append(ring(z, float(np.interp(z, zs, gs)), poly.inset(edge_break * (1.0 - np.sin(phi))).vertices))
        rings += [ring(z, g) for z, g in profile if z > -height + edge_break]
    else:
        rings = [ring(z, g) for z, g in profile]
    return np.concatenate(rings)


def _side_prism(a: float, n: np.ndarray, t: np.ndarray, length: float, mid_t: float, cfg) -> np.ndarray:
    """One convex piece per side: lower wall + chamfer, world-aligned coordinates.

    Why one piece: docs/simulator.md, "Hole and peg construction".

    Cross-section in (u = distance outward from the side line, z): (0, −D), (0, −c), (c−δ, −δ),
    (W, −δ), (W, −D); extruded along the side direction t. c is the hole's 45° edge (the chamfer, or
    the edge break of a hole without one), δ the stiff top face's thickness (both GeometryConfig).
    """
    g = cfg.geometry
    c, w, d, dt = g.hole_edge, g.wall_thickness, g.hole_depth, g.top_face_depth
    if c > dt:
        section = [(0.0, -d), (0.0, -c), (c - dt, -dt), (w, -dt), (w, -d)]
    else:
        section = [(0.0, -d), (0.0, -dt), (w, -dt), (w, -d)]
    verts = []
    for s in (mid_t - 0.5 * length, mid_t + 0.5 * length):
        for u, z in section:
            p = (a + u) * n + s * t
            verts.append((p[0], p[1], z))
    return np.asarray(verts)


def _cell_xml(cfg: SimConfig, poly: Polygon) -> str:
    g, c, cup, cam = cfg.geometry, cfg.contact, cfg.cup, cfg.camera
    normals, apo = poly.edge_normals, poly.apothems
    tangents = np.stack([-normals[:, 1], normals[:, 0]], axis=1)
    mids = poly.edge_midpoints
    lengths = poly.edge_lengths + 2 * EDGE_EXTENSION
    ext = 0.5 * poly.circumscribed_diameter + g.wall_thickness + EDGE_EXTENSION

    peg = _peg_vertices(poly, g.peg_height, g.deform, g.deform_size, g.peg_edge_break)
    meshes = [f'<mesh name="peg" vertex="{_fmt(peg)}"/>']
    sides = []
    for i in range(poly.num_sides):
        mid_t = float(mids[i] @ tangents[i])
        prism = _side_prism(float(apo[i]), normals[i], tangents[i], float(lengths[i]), mid_t, cfg)
        meshes.append(f'<mesh name="side{i}" vertex="{_fmt(prism)}"/>')
        u_mid = apo[i] + 0.5 * (g.hole_edge + g.wall_thickness)
        centre = u_mid * normals[i] + mid_t * tangents[i]
        yaw = np.arctan2(normals[i][1], normals[i][0])
        quat = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        half = (0.5 * (g.wall_thickness - g.hole_edge), 0.5 * lengths[i], 0.5 * g.top_face_depth)
        sides.append(
            f'<body name="side{i}" pos="0 0 0">'
            f'<geom name="wall{i}" class="wall" type="mesh" mesh="side{i}"/>'
            f'<geom name="top{i}" class="stiff" type="box" size="{_fmt(half)}" '
            f'pos="{centre[0]:.9g} {centre[1]:.9g} {-0.5 * g.top_face_depth:.9g}" quat="{_fmt(quat)}"/>'
            "</body>"
        )
    kv_lat = 2 * cup.damping_ratio * np.sqrt(cup.k_lateral * 2.5e-3)  # refined after compile
    sensor_z = cup.sensor_lever - g.peg_height  # O_S relative to O_R (the pivot at the peg top)
    return f"""
<mujoco model="fitrl_peg_in_hole">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{c.timestep}" integrator="implicitfast" solver="Newton" iterations="{c.iterations}"
          ls_iterations="{c.ls_iterations}" tolerance="{c.tolerance}" cone="elliptic" impratio="{c.impratio:.9g}"/>
  <visual><global offwidth="{cam.width}" offheight="{cam.height}"/><quality shadowsize="0"/></visual>
  <default>
    <geom margin="0" gap="0" friction="{c.friction} 0.005 0.0001" condim="3"/>
    <default class="wall"><geom solref="{_fmt(c.wall_solref)}" solimp="{_fmt(c.wall_solimp)}" rgba="0.55 0.57 0.6 1"/></default>
    <default class="stiff"><geom solref="{_fmt(c.stiff_solref)}" solimp="{_fmt(c.wall_solimp)}" priority="1" rgba="0.55 0.57 0.6 1"/></default>
  </default>
  <asset>{''.join(meshes)}</asset>
  <worldbody>
    <light pos="0 -0.05 0.1" dir="0 0.5 -1" directional="true" diffuse="0.8 0.8 0.8"/>
    <light pos="0.05 0 0.1" dir="-0.5 0 -1" directional="true" diffuse="0.5 0.5 0.5"/>
    <camera name="cam1" pos="0 {-cam.distance} {cam.elevation}" xyaxes="1 0 0 0 0 1" fovy="{cam.fovy_deg:.9g}"/>
    <camera name="cam2" pos="{cam.distance} 0 {cam.elevation}" xyaxes="0 1 0 0 0 1" fovy="{cam.fovy_deg:.9g}"/>
    {''.join(sides)}
    <body name="floor" pos="0 0 0">
      <geom name="floor" class="stiff" type="box" size="{ext:.9g} {ext:.9g} 0.0005" pos="0 0 {-g.hole_depth - 0.0005:.9g}"/>
    </body>
    <body name="ft" pos="0 0 {g.peg_height}">
      <site name="ft_site" pos="0 0 {sensor_z:.9g}" size="0.001"/>
      <body name="peg" pos="0 0 0">
        <joint name="cup_x" type="slide" axis="1 0 0"/>
        <joint name="cup_y" type="slide" axis="0 1 0"/>
        <joint name="cup_z" type="slide" axis="0 0 1"/>
        <joint name="cup_rx" type="hinge" axis="1 0 0" armature="{cup.rot_armature}"/>
        <joint name="cup_ry" type="hinge" axis="0 1 0" armature="{cup.rot_armature}"/>
        <joint name="cup_rz" type="hinge" axis="0 0 1" armature="{cup.rot_armature}"/>
        <geom name="peg" type="mesh" mesh="peg" density="{g.density}" solref="{_fmt(c.wall_solref)}"
              solimp="{_fmt(c.wall_solimp)}" rgba="0.85 0.6 0.2 1"/>
        <site name="peg_bottom" pos="0 0 {-g.peg_height}" size="0.0005"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="a_x" joint="cup_x" kp="{cup.k_lateral}" kv="{kv_lat:.6g}"/>
    <position name="a_y" joint="cup_y" kp="{cup.k_lateral}" kv="{kv_lat:.6g}"/>
    <position name="a_z" joint="cup_z" kp="{cup.k_axial}" kv="{kv_lat:.6g}"/>
    <position name="a_rx" joint="cup_rx" kp="{cup.k_rot}" kv="1e-3"/>
    <position name="a_ry" joint="cup_ry" kp="{cup.k_rot}" kv="1e-3"/>
    <position name="a_rz" joint="cup_rz" kp="{cup.k_rot}" kv="1e-3"/>
  </actuator>
  <sensor>
    <force name="ft_force" site="ft_site"/>
    <torque name="ft_torque" site="ft_site"/>
  </sensor>
</mujoco>
"""


def joint_inertia_diagonal(model: mujoco.MjModel) -> np.ndarray:
    """Diagonal of the joint-space inertia at qpos0 (incl. armature), used for critical damping."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return np.diag(full).copy()


def set_cup_gains(model: mujoco.MjModel, stiffness: np.ndarray, damping_ratio: float, inertia: np.ndarray) -> None:
    """Write position-actuator gains: kp = stiffness, kv = 2·ζ·sqrt(kp·m) per joint (in place)."""
    kp = np.asarray(stiffness, dtype=np.float64)
    kv = 2.0 * damping_ratio * np.sqrt(kp * inertia)
    model.actuator_gainprm[:6, 0] = kp
    model.actuator_biasprm[:6, 1] = -kp
    model.actuator_biasprm[:6, 2] = -kv


def nominal_stiffness(cfg: SimConfig) -> np.ndarray:
    c = cfg.cup
    return np.array([c.k_lateral, c.k_lateral, c.k_axial, c.k_rot, c.k_rot, c.k_rot])


def build_cell(cfg: SimConfig) -> CellModel:
    """Compile the cell for ``cfg`` with the hole at f = 0 (use :func:`set_fit_amount`)."""
    poly = make_cross_section(cfg.geometry.shape, cfg.geometry.diameter, cfg.geometry.round_sides)
    model = mujoco.MjModel.from_xml_string(_cell_xml(cfg, poly))
    inertia = joint_inertia_diagonal(model)
    set_cup_gains(model, nominal_stiffness(cfg), cfg.cup.damping_ratio, inertia)
    name2id = lambda kind, n: mujoco.mj_name2id(model, kind, n)  # noqa: E731
    side_ids = np.array([name2id(mujoco.mjtObj.mjOBJ_BODY, f"side{i}") for i in range(poly.num_sides)])
    hole_geoms = [name2id(mujoco.mjtObj.mjOBJ_GEOM, f"{p}{i}") for i in range(poly.num_sides) for p in ("wall", "top")]
    hole_geoms.append(name2id(mujoco.mjtObj.mjOBJ_GEOM, "floor"))
    return CellModel(
        model=model,
        polygon=poly,
        side_body_ids=side_ids,
        side_normals=poly.edge_normals,
        side_apothems=poly.apothems,
        peg_body_id=name2id(mujoco.mjtObj.mjOBJ_BODY, "peg"),
        peg_geom_id=name2id(mujoco.mjtObj.mjOBJ_GEOM, "peg"),
        hole_geom_ids=np.array(hole_geoms),
        ft_site_id=name2id(mujoco.mjtObj.mjOBJ_SITE, "ft_site"),
        peg_bottom_site_id=name2id(mujoco.mjtObj.mjOBJ_SITE, "peg_bottom"),
        pivot_height=cfg.geometry.peg_height,
        config=cfg,
    )


def set_fit_amount(model: mujoco.MjModel, cell: CellModel, fit: float, form_error: np.ndarray | None = None) -> None:
    """Size the hole for fit amount ``fit`` = d_hole − d_peg (m), in place on ``model``.

    The hole polygon is the peg's scaled by d_hole/d_peg, so side i moves outward by
    apothem_i · f / d_peg; ``form_error`` adds a per-side outward shift (m) for form tolerance.
    """
    f = check_fit_amount(fit)
    shift = cell.side_apothems * (f / cell.polygon.circumscribed_diameter)
    if form_error is not None:
        shift = shift + np.asarray(form_error, dtype=np.float64)
    model.body_pos[cell.side_body_ids, :2] = cell.side_normals * shift[:, None]
    model.body_pos[cell.side_body_ids, 2] = 0.0
