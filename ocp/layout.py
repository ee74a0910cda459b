"""Where every variable and constraint sits in the NLP vectors.

At one instant a formulation has a state vector x, a control vector u and
path constraints c, each a :class:`Stack` of named parts (activation, tendon
state; excitation, contraction control, reserve; moment balance, Hill
equilibrium). Each entry of a part belongs to one muscle or one coordinate
of the problem (its *member*), which is what block indexing needs.

A transcription repeats x at its state points and u at its control points;
the NLP vector and the constraint vector are then

    w = [vec(X); vec(U); theta]        (X: nx x ns, U: nu x nc, column-major)
    g = [defects; vec(PATH); initial]  (defects: nx per defect point,
                                        PATH: n_path x nc, initial: one per
                                        held state row)

with theta the static decision parameters (none in the paper's problem).
:class:`Layout` holds these sizes and answers every question about
positions: split and join, named parts, the slices of g, and the positions
of a block's variables and constraints. Nothing else computes offsets.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

__all__ = ["Part", "Stack", "Layout"]

Member = Literal["muscle", "coordinate", "parameter"]


def _index_array(values) -> np.ndarray:
    a = np.asarray(values, dtype=int).ravel()
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Part:
    """Consecutive entries of a per-instant vector that mean one thing.

    Attributes:
        name: What they are (``activation``, ``reserve``, ...).
        kind: What each entry belongs to: a muscle or a coordinate of the
            problem (or a parameter).
        members: Index of each entry's muscle or coordinate, ascending.
    """

    name: str
    kind: Member
    members: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "members", _index_array(self.members))

    @property
    def size(self) -> int:
        return int(self.members.size)


@dataclass(frozen=True, eq=False)
class Stack:
    """A vector made of named parts, one after the other."""

    parts: tuple[Part, ...] = ()

    def __post_init__(self) -> None:
        names = [p.name for p in self.parts]
        if len(set(names)) != len(names):
            raise ValueError(f"parts must have distinct names, got {names}")

    @staticmethod
    def of(*parts: tuple[str, Member, Iterable[int]]) -> Stack:
        """A stack from (name, kind, members) triples; empty parts are left out."""
        return Stack(tuple(Part(n, k, m) for n, k, m in parts if np.size(m)))

    @property
    def size(self) -> int:
        return sum(p.size for p in self.parts)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts)

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def part(self, name: str) -> Part:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(f"no part {name!r}; parts: {', '.join(self.names)}")

    def rows(self, name: str) -> slice:
        """The rows of part `name`."""
        start = 0
        for p in self.parts:
            if p.name == name:
                return slice(start, start + p.size)
            start += p.size
        raise KeyError(f"no part {name!r}; parts: {', '.join(self.names)}")

    def select(self, muscles: np.ndarray, coordinates: np.ndarray) -> np.ndarray:
        """Rows whose member is one of `muscles` (indices into the problem's
        muscles) or `coordinates`, in stack order: the rows of the same stack
        built for the subproblem of those muscles and coordinates."""
        wanted = {"muscle": np.asarray(muscles), "coordinate": np.asarray(coordinates)}
        out, start = [], 0
        for p in self.parts:
            keep = np.isin(p.members, wanted.get(p.kind, np.arange(0)))
            out.append(start + np.flatnonzero(keep))
            start += p.size
        return np.concatenate(out) if out else np.arange(0)

    def fill(self, values: dict[str, np.ndarray | float], columns: int) -> np.ndarray:
        """A (size, columns) array with each named part set to its value
        (broadcast: a scalar, a (part size,) or a (part size, columns)
        array); parts not named are 0."""
        out = np.zeros((self.size, columns))
        for name, v in values.items():
            v = np.asarray(v, dtype=float)
            if v.ndim == 1:
                v = v[:, None]
            out[self.rows(name)] = v
        return out


@dataclass(frozen=True, eq=False)
class Layout:
    """Positions in the NLP vector w and the constraint vector g of one
    transcribed problem (see the module documentation).

    Attributes:
        x, u, path: Per-instant states, controls and path constraints.
        state_points: ns, the columns of X.
        control_points: nc, the columns of U and PATH.
        defect_points: Number of defect blocks (nx defects each).
        held: Rows of x whose initial slope is held (one constraint each,
            the last rows of g).
        theta: Static decision parameters (one entry each).
    """

    x: Stack
    u: Stack
    path: Stack
    state_points: int
    control_points: int
    defect_points: int
    held: np.ndarray = field(default_factory=lambda: _index_array(()))
    theta: Stack = field(default_factory=Stack)

    def __post_init__(self) -> None:
        object.__setattr__(self, "held", _index_array(self.held))

    # ---- sizes ----------------------------------------------------------------
    @property
    def nx(self) -> int:
        return self.x.size

    @property
    def nu(self) -> int:
        return self.u.size

    @property
    def n_path(self) -> int:
        return self.path.size

    @property
    def n_theta(self) -> int:
        return self.theta.size

    @property
    def n_w(self) -> int:
        return self.nx * self.state_points + self.nu * self.control_points + self.n_theta

    @property
    def n_defects(self) -> int:
        return self.nx * self.defect_points

    @property
    def n_initial(self) -> int:
        return int(self.held.size)

    @property
    def n_g(self) -> int:
        return self.n_defects + self.n_path * self.control_points + self.n_initial

    # ---- w ----------------------------------------------------------------------
    @property
    def states_slice(self) -> slice:
        return slice(0, self.nx * self.state_points)

    @property
    def controls_slice(self) -> slice:
        start = self.nx * self.state_points
        return slice(start, start + self.nu * self.control_points)

    @property
    def theta_slice(self) -> slice:
        return slice(self.n_w - self.n_theta, self.n_w)

    def states(self, w: np.ndarray) -> np.ndarray:
        """X (nx, ns) from w."""
        w = np.asarray(w).ravel()
        return w[self.states_slice].reshape(self.state_points, self.nx).T

    def controls(self, w: np.ndarray) -> np.ndarray:
        """U (nu, nc) from w."""
        w = np.asarray(w).ravel()
        return w[self.controls_slice].reshape(self.control_points, self.nu).T

    def parameters(self, w: np.ndarray) -> np.ndarray:
        """theta (n_theta,) from w."""
        return np.asarray(w).ravel()[self.theta_slice]

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(X, U) from w."""
        return self.states(w), self.controls(w)

    def join(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """w from X (nx, ns), U (nu, nc) and theta (default zeros)."""
        theta = np.zeros(self.n_theta) if theta is None else np.asarray(theta, dtype=float)
        return np.concatenate([np.asarray(x).T.ravel(), np.asarray(u).T.ravel(), theta])

    def state(self, w: np.ndarray, name: str) -> np.ndarray:
        """Part `name` of the states, (part size, ns)."""
        return self.states(w)[self.x.rows(name)]

    def control(self, w: np.ndarray, name: str) -> np.ndarray:
        """Part `name` of the controls, (part size, nc)."""
        return self.controls(w)[self.u.rows(name)]

    def bounds(
        self,
        x_bounds: tuple[np.ndarray, np.ndarray],
        u_bounds: tuple[np.ndarray, np.ndarray],
        theta_bounds: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx) of w from per-instant bounds of x and u."""
        th = theta_bounds or (np.zeros(self.n_theta), np.zeros(self.n_theta))
        lo = np.concatenate(
            [
                np.tile(x_bounds[0], self.state_points),
                np.tile(u_bounds[0], self.control_points),
                th[0],
            ]
        )
        hi = np.concatenate(
            [
                np.tile(x_bounds[1], self.state_points),
                np.tile(u_bounds[1], self.control_points),
                th[1],
            ]
        )
        return lo, hi

    # ---- g ----------------------------------------------------------------------
    @property
    def defects_slice(self) -> slice:
        return slice(0, self.n_defects)

    @property
    def path_slice(self) -> slice:
        return slice(self.n_defects, self.n_defects + self.n_path * self.control_points)

    @property
    def initial_slice(self) -> slice:
        return slice(self.n_g - self.n_initial, self.n_g)

    def defect_values(self, g: np.ndarray) -> np.ndarray:
        """The defect entries of a g-shaped vector (values or multipliers),
        (defect points, nx)."""
        return np.asarray(g).ravel()[self.defects_slice].reshape(self.defect_points, self.nx)

    def path_values(self, g: np.ndarray) -> np.ndarray:
        """The path entries of a g-shaped vector, (n_path, nc)."""
        flat = np.asarray(g).ravel()[self.path_slice]
        return flat.reshape(self.control_points, self.n_path).T

    def initial_values(self, g: np.ndarray) -> np.ndarray:
        """The initial-slope entries of a g-shaped vector, (nx,): zero for
        the rows whose slope is not held."""
        out = np.zeros(self.nx)
        out[self.held] = np.asarray(g).ravel()[self.initial_slice]
        return out

    # ---- blocks -----------------------------------------------------------------
    def variable_index(self, muscles: np.ndarray, coordinates: np.ndarray) -> np.ndarray:
        """Positions in w of the variables of the muscles and coordinates
        given (indices into the problem's), in the order of the subproblem's
        own w."""
        xr = self.x.select(muscles, coordinates)
        ur = self.u.select(muscles, coordinates)
        tr = self.theta.select(muscles, coordinates)
        return np.r_[
            _grid(xr, self.state_points, self.nx),
            _grid(ur, self.control_points, self.nu, self.controls_slice.start),
            self.theta_slice.start + tr,
        ]

    def constraint_index(self, muscles: np.ndarray, coordinates: np.ndarray) -> np.ndarray:
        """Positions in g of the constraints of the muscles and coordinates
        given, in the order of the subproblem's own g."""
        xr = self.x.select(muscles, coordinates)
        pr = self.path.select(muscles, coordinates)
        held = np.searchsorted(self.held, xr[np.isin(xr, self.held)])
        return np.r_[
            _grid(xr, self.defect_points, self.nx),
            _grid(pr, self.control_points, self.n_path, self.path_slice.start),
            self.initial_slice.start + held,
        ]


def _grid(rows: np.ndarray, points: int, stride: int, offset: int = 0) -> np.ndarray:
    """Positions of `rows` of a (stride, points) matrix stored column by column."""
    return offset + (np.arange(points)[:, None] * stride + np.asarray(rows)[None, :]).ravel()
