"""Analytic static stability of axis-aligned box structures: the support rule and a friction LP.

* Support rule (exact for trees): when every block rests on exactly one body (block or ground) the
  contact forces are statically determinate: the load through each contact is the weight of the
  block and everything it carries, applied at their combined centre of mass, so the structure
  stands iff that centre lies strictly inside each contact region.
* Load split (planar scenes with only vertical contacts; sufficient): pass each block's load down
  to its supports top-down, all of it to one support whose region holds the resultant, otherwise
  split by the lever rule between the nearest supports on either side. Success exhibits an
  equilibrium with vertical forces only, so the structure stands; failure goes to the LP.
* Equilibrium LP (bridges, blocks on several supports, side contacts): is there a set of
  non-negative contact forces inside linearised Coulomb friction cones, applied at the corners of
  each contact region, that balances gravity on every block (forces and moments)? Solved as a
  feasibility problem with scipy's HiGHS. Single-layer scenes use the exact planar reduction.

docs/stability.md states where each is exact. Positions are scaled by the smallest block dimension
and masses by the largest, so the LP is well conditioned at any scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from goalrl.backends._contacts import GROUND, Boxes, Contact

FRICTION = 0.6  # Coulomb coefficient, as in the simulating backends
EDGE_MARGIN = 1e-6  # relative: a centre of mass this close to a support edge counts as outside


@dataclass(frozen=True)
class Verdict:
    """stable, the rule that decided ("support", "split", "lp", "floating"), failing blocks."""

    stable: bool
    rule: str
    failing: tuple[int, ...] = ()


def decide(boxes: Boxes, contacts: list[Contact], scale: float, planar: bool) -> Verdict:
    """Static stability of ``boxes`` given their ``contacts``; the support rule first, LP if needed."""
    n = len(boxes.mass)
    vertical = [c for c in contacts if c.axis == 2]
    supporters = np.bincount([c.b for c in vertical], minlength=n)
    has_side = len(vertical) < len(contacts)
    if (supporters == 0).any() and not has_side:
        return Verdict(False, "floating", tuple(int(i) for i in np.flatnonzero(supporters == 0)))
    if (supporters == 1).all():
        failing = support_rule(boxes, vertical, scale)
        if not failing:
            return Verdict(True, "support")
        if not has_side:
            return Verdict(False, "support", failing)
    elif planar and load_split(boxes, vertical, scale):  # side contacts may carry nothing
        return Verdict(True, "split")
    return Verdict(equilibrium_lp(boxes, contacts, scale, planar), "lp")


def support_rule(boxes: Boxes, vertical: list[Contact], scale: float) -> tuple[int, ...]:
    """Blocks whose carried centre of mass lies outside their single support (empty: stands).

    ``vertical`` must hold exactly one supporting contact per block.
    """
    margins = support_margins(boxes, vertical)
    return tuple(int(i) for i in np.flatnonzero(margins <= EDGE_MARGIN * scale))


def support_margins(boxes: Boxes, vertical: list[Contact]) -> np.ndarray:
    """Per block: how far (m) its carried centre of mass lies inside its single support's edge
    (negative: outside), shape (N,). ``vertical`` holds exactly one supporting contact per block."""
    below = {c.b: c for c in vertical}
    mass = boxes.mass.copy()
    moment = boxes.com * boxes.mass[:, None]
    for i in np.argsort(-boxes.lo[:, 2], kind="stable"):
        s = below[int(i)].a
        if s != GROUND:
            mass[s] += mass[i]
            moment[s] += moment[i]
    com = (moment / mass[:, None])[:, :2]
    lo = np.array([below[i].lo[:2] for i in range(len(mass))])
    hi = np.array([below[i].hi[:2] for i in range(len(mass))])
    return np.minimum(com - lo, hi - com).min(axis=1)


def load_split(boxes: Boxes, vertical: list[Contact], scale: float) -> bool:
    """True when the greedy top-down split finds vertical support forces for every block (x only).

    A sufficient test for planar scenes whose contacts are all horizontal faces.
    """
    margin = EDGE_MARGIN * scale
    loads: list[list[tuple[float, float]]] = [[] for _ in boxes.mass]  # (x m, force) per block
    regions: list[list[tuple[float, float, int]]] = [[] for _ in boxes.mass]
    for c in vertical:
        regions[c.b].append((c.lo[0] + margin, c.hi[0] - margin, c.a))
    for i in np.argsort(-boxes.lo[:, 2], kind="stable"):
        force = boxes.mass[i] + sum(f for _, f in loads[i])
        x = (boxes.mass[i] * boxes.com[i, 0] + sum(f * xf for xf, f in loads[i])) / force
        parts = _split(x, force, [r for r in regions[i] if r[0] < r[1]])
        if parts is None:
            return False
        for xp, fp, body in parts:
            if body != GROUND:
                loads[body].append((xp, fp))
    return True


def _split(
    x: float, force: float, regions: list[tuple[float, float, int]]
) -> list[tuple[float, float, int]] | None:
    """Point loads (x, force, body) on the supports that carry ``force`` at ``x``; None if none."""
    for lo, hi, body in regions:
        if lo <= x <= hi:
            return [(x, force, body)]
    left = max((r for r in regions if r[1] < x), key=lambda r: r[1], default=None)
    right = min((r for r in regions if r[0] > x), key=lambda r: r[0], default=None)
    if left is None or right is None:
        return None
    share = (right[0] - x) / (right[0] - left[1])  # lever rule: the left support's share
    return [(left[1], force * share, left[2]), (right[0], force * (1 - share), right[2])]


def equilibrium_lp(
    boxes: Boxes, contacts: list[Contact], scale: float, planar: bool, margin: float | None = None
) -> bool:
    """True when frictional contact forces exist that hold every block in static equilibrium.

    ``margin`` (m): every contact region shrunk by this much on each side (negative: grown) before
    the forces are placed at its corners; default ``EDGE_MARGIN * scale``, the label's own."""
    dims = (0, 2) if planar else (0, 1, 2)
    margin = EDGE_MARGIN * scale if margin is None else margin
    columns, points, owners = _generators(contacts, dims, margin)
    if not columns:
        return False
    a_eq = _equilibrium_matrix(boxes, dims, np.array(columns), np.array(points), owners, scale)
    b_eq = np.zeros(a_eq.shape[0])
    b_eq[len(dims) - 1 :: _rows_per_block(dims)] = boxes.mass / boxes.mass.max()
    res = linprog(np.zeros(a_eq.shape[1]), A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    return bool(res.status == 0)


def _rows_per_block(dims: tuple[int, ...]) -> int:
    return 3 if len(dims) == 2 else 6  # planar: fx, fz, moment; 3D: 3 forces, 3 moments


def _generators(
    contacts: list[Contact], dims: tuple[int, ...], margin: float
) -> tuple[list[np.ndarray], list[np.ndarray], list[tuple[int, int]]]:
    """Friction-cone edge directions at every region corner: (direction, point, (a, b)) lists."""
    cols, pts, owners = [], [], []
    for c in contacts:
        tangents = [k for k in dims if k != c.axis]
        lo, hi = c.lo.copy(), c.hi.copy()
        lo[tangents] += margin
        hi[tangents] -= margin
        if (lo[tangents] >= hi[tangents]).any():
            continue
        for corner in _corners(lo, hi, tangents):
            for t in tangents:
                for sign in (1.0, -1.0):
                    d = np.zeros(3)
                    d[c.axis], d[t] = 1.0, sign * FRICTION
                    cols.append(d)
                    pts.append(corner)
                    owners.append((c.a, c.b))
    return cols, pts, owners


def _corners(lo: np.ndarray, hi: np.ndarray, tangents: list[int]) -> list[np.ndarray]:
    out = [lo.copy()]
    for t in tangents:
        out = out + [_set(p, t, hi[t]) for p in out]
    return out


def _set(p: np.ndarray, k: int, value: float) -> np.ndarray:
    q = p.copy()
    q[k] = value
    return q


def _equilibrium_matrix(
    boxes: Boxes, dims: tuple[int, ...], dirs: np.ndarray, pts: np.ndarray,
    owners: list[tuple[int, int]], scale: float,
) -> np.ndarray:
    """Rows: per block, force balance along ``dims`` then moment balance (about its COM)."""
    rows = _rows_per_block(dims)
    a_eq = np.zeros((len(boxes.mass) * rows, len(dirs)))
    for col, (d, p, (a, b)) in enumerate(zip(dirs, pts, owners, strict=True)):
        for body, sign in ((b, 1.0), (a, -1.0)):
            if body == GROUND:
                continue
            r = (p - boxes.com[body]) / scale
            wrench = sign * np.concatenate([d[list(dims)], _moment(r, d, dims)])
            a_eq[body * rows : (body + 1) * rows, col] = wrench
    return a_eq


def _moment(r: np.ndarray, d: np.ndarray, dims: tuple[int, ...]) -> np.ndarray:
    if len(dims) == 2:
        return np.array([r[2] * d[0] - r[0] * d[2]])  # about y
    return np.cross(r, d)
