"""Peg and hole cross-sections (paper §2.1: equal cross-section, non-cylindrical parts).

A cross-section is a convex polygon given by its vertices (metres, counter-clockwise, centred on the
part axis). Its size is its *circumscribed diameter* d (the paper's d_p, d_h). The fit amount
f = d_hole − d_peg (docs/method.md §1, Table 1 sign) sizes the hole as the peg's polygon scaled by
d_hole / d_peg, so every side of the hole moves outward by ``apothem_i · f / d_peg``.

Examples:
    >>> poly = make_cross_section("irregular_hexagon", diameter=0.010)
    >>> round(poly.circumscribed_diameter * 1e3, 6)
    10.0
    >>> len(poly.vertices)
    6
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Vertex angles (degrees) of the default irregular hexagon. All vertices lie on the circumscribed
#: circle (so d is exactly its diameter); the uneven spacing (sides of 50°, 65°, 65°, 60°, 60°, 60°)
#: makes the part asymmetric, as the paper's "irregular hexagon", while staying clearly convex.
IRREGULAR_HEXAGON_ANGLES_DEG = (0.0, 50.0, 115.0, 180.0, 240.0, 300.0)

SHAPES = ("irregular_hexagon", "regular_hexagon", "square", "round")


@dataclass(frozen=True)
class Polygon:
    """A convex cross-section, vertices ``[k, 2]`` in metres, counter-clockwise."""

    vertices: np.ndarray

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
            raise ValueError(f"a polygon needs vertices of shape [k>=3, 2], got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("polygon vertices must be finite")
        e = np.roll(v, -1, axis=0) - v
        lengths = np.linalg.norm(e, axis=1)
        scale = max(float(np.max(np.linalg.norm(v, axis=1))), 1e-12)
        if np.min(lengths) < 1e-6 * scale:
            raise ValueError(
                f"degenerate polygon: shortest side {np.min(lengths):.3g} m (must be > {1e-6 * scale:.3g} m)"
            )
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        if np.all(cross < 0):
            v = v[::-1].copy()
            e = np.roll(v, -1, axis=0) - v
            cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        if not np.all(cross > 1e-9 * scale**2):
            raise ValueError(
                "polygon must be strictly convex (all turns the same way, no collinear vertices); "
                f"turn cross products {np.round(cross / scale**2, 6).tolist()}"
            )
        if not np.all(self._apothems(v) > 0):
            raise ValueError("polygon must contain its centre (0, 0) strictly inside")
        object.__setattr__(self, "vertices", v)

    @staticmethod
    def _apothems(v: np.ndarray) -> np.ndarray:
        a, b = v, np.roll(v, -1, axis=0)
        e = b - a
        n = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.linalg.norm(e, axis=1, keepdims=True)
        return np.einsum("ij,ij->i", a, n)

    @property
    def num_sides(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def circumscribed_diameter(self) -> float:
        """Diameter of the smallest circle about the centre holding all vertices (the paper's d)."""
        return 2.0 * float(np.max(np.linalg.norm(self.vertices, axis=1)))

    @property
    def edge_normals(self) -> np.ndarray:
        """Outward unit normals of the sides, ``[k, 2]``; side i runs from vertex i to i+1."""
        e = np.roll(self.vertices, -1, axis=0) - self.vertices
        return np.stack([e[:, 1], -e[:, 0]], axis=1) / np.linalg.norm(e, axis=1, keepdims=True)

    @property
    def apothems(self) -> np.ndarray:
        """Distance from the centre to each side's line, ``[k]``."""
        return self._apothems(self.vertices)

    @property
    def edge_lengths(self) -> np.ndarray:
        return np.linalg.norm(np.roll(self.vertices, -1, axis=0) - self.vertices, axis=1)

    @property
    def edge_midpoints(self) -> np.ndarray:
        return 0.5 * (self.vertices + np.roll(self.vertices, -1, axis=0))

    def scaled(self, factor: float) -> "Polygon":
        if not factor > 0:
            raise ValueError(f"scale factor must be > 0, got {factor}")
        return Polygon(self.vertices * factor)

    @property
    def area(self) -> float:
        """Enclosed area (shoelace formula, m²)."""
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

    def max_inset(self) -> float:
        """Largest :meth:`inset` distance that keeps every side (at least half its length) and the centre.

        Moving the side lines inward by ``b`` shortens side i by ``b·(cot-term of its two corners)``;
        the limit keeps each side at least half its length and ``b`` below half the smallest apothem.
        """
        n = self.edge_normals
        # a vertex between sides i-1 and i moves by b·tan(φ/2) along each of its sides (φ: the turn angle)
        cos_turn = np.clip(np.einsum("ij,ij->i", np.roll(n, 1, axis=0), n), -1.0, 1.0)
        tan_half = np.sqrt((1.0 - cos_turn) / (1.0 + cos_turn))
        shrink = tan_half + np.roll(tan_half, -1)  # side i loses b·(tan_i + tan_{i+1})
        return float(min(np.min(0.5 * self.edge_lengths / shrink), 0.5 * np.min(self.apothems)))

    def inset(self, distance: float) -> "Polygon":
        """The polygon with every side line moved inward by ``distance`` (m): a constant-width offset.

        This is the bottom face of a prism whose bottom edge carries a 45° edge break of that size.
        """
        b = float(distance)
        limit = self.max_inset()
        if not (np.isfinite(b) and 0.0 <= b <= limit):
            raise ValueError(
                f"inset distance={b!r} m ({b * 1e3:.4g} mm): expected [0, {limit * 1e3:.4g}] mm for this "
                "cross-section (beyond it a side shrinks below half its length)"
            )
        if b == 0.0:
            return self
        n_prev, n = np.roll(self.edge_normals, 1, axis=0), self.edge_normals
        # vertex i lies on sides i-1 and i: moving both lines by -b moves it by -b·(n_prev+n)/(1+n_prev·n)
        miter = (n_prev + n) / (1.0 + np.einsum("ij,ij->i", n_prev, n))[:, None]
        return Polygon(self.vertices - b * miter)


def regular_polygon(num_sides: int, diameter: float, phase_deg: float = 0.0) -> Polygon:
    if num_sides < 3:
        raise ValueError(f"a regular polygon needs at least 3 sides, got {num_sides}")
    ang = np.deg2rad(phase_deg + 360.0 * np.arange(num_sides) / num_sides)
    return Polygon(0.5 * diameter * np.stack([np.cos(ang), np.sin(ang)], axis=1))


def make_cross_section(shape: str, diameter: float = 0.010, round_sides: int = 24) -> Polygon:
    """Build one of :data:`SHAPES` with the given circumscribed diameter (metres)."""
    if not 1e-3 <= diameter <= 0.1:
        raise ValueError(f"diameter {diameter} m outside the supported range [0.001, 0.1] m")
    if shape == "irregular_hexagon":
        ang = np.deg2rad(np.asarray(IRREGULAR_HEXAGON_ANGLES_DEG))
        return Polygon(0.5 * diameter * np.stack([np.cos(ang), np.sin(ang)], axis=1))
    if shape == "regular_hexagon":
        return regular_polygon(6, diameter)
    if shape == "square":
        return regular_polygon(4, diameter, phase_deg=45.0)
    if shape == "round":
        if round_sides < 8:
            raise ValueError(f"round_sides must be >= 8 for a round part, got {round_sides}")
        return regular_polygon(round_sides, diameter)
    raise ValueError(f"unknown shape {shape!r}; allowed: {', '.join(SHAPES)}")
