"""SFRS propagation p(k+1) = Phi(k) p(k) (eqs. phi_u, phi_dy, transition-t), twice.

``propagate_dense``: the paper's formulation over the whole grid. Phi(k) = sum_u Phi^u(k)
with Phi^u_ji = p_i^u(k) when input u takes state i to j (eq. phi_u), applied input by input to
the full probability vector [n_states]; successor states are computed from the metric state
values (x, y, vx, vy). The reference for tests and the benchmark baseline.

``propagate_sparse``: the fast path. Only states with probability are stored; the successor of
state i under input u is ``i + offset[w(i), u]`` (the linear index is affine in the component
indices and every displacement depends only on the velocity pair w and u), duplicates are
summed with a bincount over the bounding index range (positions are padded so that no bounds
test is needed; the padding collects what leaves the grid). With ``full_final=False`` the last step
computes only the position marginal, using the input table collapsed onto the few distinct
position displacements of each velocity pair (what P_col, accuracy and markers need).

Both return the probability that leaves the grid at every step; it is never dropped silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from reach_risk_ros.core.sfrs.grid import SfrsGrid, SnappedState
from reach_risk_ros.core.sfrs.inputs import InputTables


@dataclass(frozen=True)
class SparseDistribution:
    """Probability over grid states: linear indices [S] (int64, ascending) and masses [S]."""

    index: torch.Tensor
    prob: torch.Tensor

    def to_dense(self, n_states: int) -> torch.Tensor:
        """The full probability vector [n_states]."""
        dense = torch.zeros(n_states, dtype=torch.float64, device=self.prob.device)
        dense[self.index] = self.prob
        return dense


@dataclass(frozen=True)
class Propagation:
    """Result of a propagation over ``steps`` steps.

    ``positions``: [steps, nx, ny] position marginal after each step k = 1..steps;
    ``left_grid``: [steps] mass that left the grid during each step;
    ``states``: the full distributions after each step (the last one only with full_final).
    """

    positions: torch.Tensor
    left_grid: torch.Tensor
    states: tuple[SparseDistribution, ...]


def initial_distribution(grid: SfrsGrid, state: SnappedState) -> SparseDistribution:
    """Sparse distribution of a snapped initial state."""
    index = torch.tensor(state.indices, dtype=torch.int64, device=grid.device)
    prob = torch.tensor(state.weights, dtype=torch.float64, device=grid.device)
    order = torch.argsort(index)
    return SparseDistribution(index[order], prob[order])


class SparsePropagator:
    """Precomputed successor offsets of a grid; ``propagate`` runs the fast path.

    Internally states live on a position grid padded by the largest displacement on every
    side, so a successor index is always ``index + offset[w, u]`` with no bounds test; mass
    that lands in the padding has left the grid and is summed after the aggregation. Input
    tables must be zero where the next velocity leaves the velocity axes (``split_table``).
    """

    def __init__(self, grid: SfrsGrid) -> None:
        self.grid = grid
        g = grid
        w = torch.arange(g.nw, device=g.device)
        ivx_w, ivy_w = w // g.nvy, w % g.nvy
        dx = g.disp_x[ivx_w]  # [nw, nu]
        dy = g.disp_y[ivy_w]
        if g.split_positions:
            # four (dx, dy) successors per input with bilinear weights, [nw, nu, 4]
            fx, fy = g.frac_x[ivx_w][..., None], g.frac_y[ivy_w][..., None]
            bx = torch.tensor([0, 1, 0, 1], device=g.device)
            by = torch.tensor([0, 0, 1, 1], device=g.device)
            dx = dx[..., None] + bx
            dy = dy[..., None] + by
            weight = torch.where(bx == 1, fx, 1.0 - fx) * torch.where(by == 1, fy, 1.0 - fy)
            self.combo_weight: torch.Tensor | None = weight
        else:
            dx, dy = dx[..., None], dy[..., None]
            self.combo_weight = None
            weight = torch.ones(dx.shape, dtype=torch.float64, device=g.device)
        self.pad_x = int(dx.abs().max())
        self.pad_y = int(dy.abs().max())
        self.nxp = g.nx + 2 * self.pad_x
        self.nyp = g.ny + 2 * self.pad_y
        velocity_shift = (g.shift_vx * g.nvy + g.shift_vy)[None, :, None]
        offset = (dx * self.nyp + dy) * g.nw + velocity_shift  # [nw, nu, J]
        self.offset = offset[..., 0] if self.combo_weight is None else offset
        self.velocity_inside = g.velocity_inside
        # the few distinct position displacements of each velocity pair ("slots"): the last step
        # needs only the position marginal, so it sums the inputs of a slot first
        pos_offset = (dx * self.nyp + dy).reshape(g.nw, -1)  # [nw, nu * J]
        slots = [torch.unique(row, return_inverse=True) for row in pos_offset]
        self.n_slots = max(len(values) for values, _ in slots)
        self.slot_offset = torch.zeros(g.nw, self.n_slots, dtype=torch.int64, device=g.device)
        slot_of = torch.zeros(g.nw, pos_offset.shape[1], dtype=torch.int64, device=g.device)
        for w_i, (values, inverse) in enumerate(slots):
            self.slot_offset[w_i, : len(values)] = values
            slot_of[w_i] = inverse
        n_combo = weight.shape[-1]
        u_of = torch.arange(g.nu, device=g.device).repeat_interleave(n_combo)  # [nu * J]
        #: [nw, n_slots, nu]: share of input u of pair w that lands on that slot's displacement
        slot_weight = torch.zeros(g.nw, self.n_slots * g.nu, dtype=torch.float64,
                                  device=g.device)
        slot_weight.scatter_add_(1, slot_of * g.nu + u_of, weight.reshape(g.nw, -1))
        self.slot_onehot = slot_weight.reshape(g.nw, self.n_slots, g.nu)
        #: the same restricted to admissible inputs, for the factored eq. (u) rows
        self.slot_admissible = self.slot_onehot * g.admissible_f64[:, None, :]
        inside = torch.zeros(self.nxp, self.nyp, dtype=torch.bool, device=g.device)
        inside[self.pad_x : self.pad_x + g.nx, self.pad_y : self.pad_y + g.ny] = True
        self.position_inside = inside.flatten()  # [nxp * nyp]

    # ------------------------------------------------------------------ index spaces
    def to_padded(self, index: torch.Tensor) -> torch.Tensor:
        """Grid linear indices -> padded indices."""
        g = self.grid
        w = index % g.nw
        pos = index // g.nw
        ix, iy = pos // g.ny, pos % g.ny
        return ((ix + self.pad_x) * self.nyp + iy + self.pad_y) * g.nw + w

    def to_grid(self, padded: torch.Tensor) -> torch.Tensor:
        """Padded indices (inside the grid) -> grid linear indices."""
        g = self.grid
        w = padded % g.nw
        pos = padded // g.nw
        ix, iy = pos // self.nyp - self.pad_x, pos % self.nyp - self.pad_y
        return (ix * g.ny + iy) * g.nw + w

    def split_table(self, table: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(table restricted to next velocities on the grid, mass leaving the axes per w).

        ``table``: [..., nw, nu]; returns ([..., nw, nu], [..., nw]).
        """
        if self.grid.admissible_keeps_velocity:
            return table, torch.zeros(table.shape[:-1], dtype=table.dtype, device=table.device)
        inside = table * self.velocity_inside
        return inside, (table - inside).sum(dim=-1)

    # ------------------------------------------------------------------ steps
    def step_padded(
        self,
        index: torch.Tensor,
        prob: torch.Tensor,
        rows: _Rows,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step on padded indices; returns (next index, next prob, mass leaving the grid)."""
        g = self.grid
        if index.numel() == 0:  # everything has left the grid already
            return index, prob, torch.zeros((), dtype=torch.float64, device=prob.device)
        w = index % g.nw
        q, left = rows.masses(w, prob)
        if self.combo_weight is None:
            q = q.flatten()
            target = (index[:, None] + self.offset[w]).flatten()
        else:
            q = (q[:, :, None] * self.combo_weight[w]).flatten()
            target = (index[:, None, None] + self.offset[w]).flatten()
        lo = int(target.min())
        summed = torch.bincount(target - lo, weights=q)
        local = summed.nonzero().flatten()
        nxt = local + lo
        mass = summed[local]
        inside = self.position_inside[nxt // g.nw]
        left = left + mass[~inside].sum()
        return nxt[inside], mass[inside], left

    def final_positions_padded(
        self,
        index: torch.Tensor,
        prob: torch.Tensor,
        rows: _Rows,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Position marginal [nx, ny] after one more step, and the mass leaving the grid."""
        g = self.grid
        w = index % g.nw
        collapsed = rows.slot_masses(self)  # [nw, n_slots]
        q = (prob[:, None] * collapsed[w]).flatten()
        target = ((index // g.nw)[:, None] + self.slot_offset[w]).flatten()
        pos = torch.bincount(target, weights=q, minlength=self.nxp * self.nyp).to(torch.float64)
        left = rows.velocity_leaving(w, prob) + pos[~self.position_inside].sum()
        pos = pos.reshape(self.nxp, self.nyp)
        return pos[self.pad_x : self.pad_x + g.nx, self.pad_y : self.pad_y + g.ny], left

    def positions_padded(self, index: torch.Tensor, prob: torch.Tensor) -> torch.Tensor:
        """Position marginal [nx, ny] of a distribution on padded indices."""
        g = self.grid
        pos = torch.bincount(index // g.nw, weights=prob, minlength=self.nxp * self.nyp).to(
            torch.float64)
        pos = pos.reshape(self.nxp, self.nyp)
        return pos[self.pad_x : self.pad_x + g.nx, self.pad_y : self.pad_y + g.ny]

    def _rows(
        self, tables: InputTables | torch.Tensor, k: int,
        dense: dict[int, torch.Tensor] | None = None,
    ) -> _Rows:
        """Rows of step k; ``dense``: a per-call cache of ``tables.dense`` (built at most once)."""
        g = self.grid
        if isinstance(tables, InputTables):
            fallback = k in tables.explicit or k in tables.fallback_steps
            if not fallback and g.admissible_keeps_velocity:
                return _Rows(g, None, tables.ptilde[k], None)
            table = tables.explicit.get(k)
            if table is None:  # a fallback step without its table, or velocity may leave
                cache = {} if dense is None else dense
                if not cache:
                    cache.update(enumerate(tables.dense(g)))
                table = cache[k]
        else:
            table = tables[k]
        inside, leave = self.split_table(table)
        return _Rows(g, inside, None, leave)

    def step(
        self, dist: SparseDistribution, table: torch.Tensor
    ) -> tuple[SparseDistribution, torch.Tensor]:
        """One step with the normalised input table [nw, nu]; returns (next, left-grid mass)."""
        rows = self._rows(table[None], 0)
        idx, prob, left = self.step_padded(self.to_padded(dist.index), dist.prob, rows)
        return SparseDistribution(self.to_grid(idx), prob), left

    def propagate(
        self,
        start: SparseDistribution,
        tables: InputTables | torch.Tensor,
        full_final: bool = False,
        keep_states: bool = False,
    ) -> Propagation:
        """Propagate over the steps of ``tables`` (InputTables or eq. (u) rows [steps, nw, nu]).

        ``keep_states``: also return the full sparse distribution after every step (tests);
        ``full_final``: propagate the full state at the last step too (implies keep_states).
        """
        keep_states = keep_states or full_final
        steps = tables.steps if isinstance(tables, InputTables) else int(tables.shape[0])
        positions = []
        left = []
        states: list[SparseDistribution] = []
        index, prob = self.to_padded(start.index), start.prob
        dense: dict[int, torch.Tensor] = {}
        for k in range(steps):
            rows = self._rows(tables, k, dense)
            if k == steps - 1 and not full_final:
                pos, lost = self.final_positions_padded(index, prob, rows)
                positions.append(pos)
                left.append(lost)
                break
            index, prob, lost = self.step_padded(index, prob, rows)
            if keep_states:
                states.append(SparseDistribution(self.to_grid(index), prob))
            positions.append(self.positions_padded(index, prob))
            left.append(lost)
        return Propagation(torch.stack(positions), torch.stack(left), tuple(states))


class _Rows:
    """The eq. (u) rows of one step: an explicit table or the factored form (ptilde)."""

    def __init__(
        self,
        grid: SfrsGrid,
        table: torch.Tensor | None,
        ptilde: torch.Tensor | None,
        leave: torch.Tensor | None,
    ) -> None:
        self.grid = grid
        self.table = table
        self.ptilde = ptilde
        self.leave = leave

    def masses(self, w: torch.Tensor, prob: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """prob_s * p^u(w_s) for every state and input [S, nu], and the velocity-leaving mass."""
        if self.table is not None and self.leave is not None:
            return prob[:, None] * self.table[w], (prob * self.leave[w]).sum()
        assert self.ptilde is not None
        rows = self.grid.admissible_f64[w] * self.ptilde  # eq. (u) numerators
        q = rows * (prob / rows.sum(dim=1))[:, None]
        return q, torch.zeros((), dtype=torch.float64, device=prob.device)

    def slot_masses(self, propagator: SparsePropagator) -> torch.Tensor:
        """Input probability summed per displacement slot of every velocity pair [nw, slots]."""
        if self.table is not None:
            return (propagator.slot_onehot * self.table[:, None, :]).sum(dim=-1)
        assert self.ptilde is not None
        slots = propagator.slot_admissible @ self.ptilde  # the slots partition the inputs
        return slots / slots.sum(dim=1, keepdim=True)

    def velocity_leaving(self, w: torch.Tensor, prob: torch.Tensor) -> torch.Tensor:
        """Mass whose next velocity leaves the axes."""
        if self.leave is None:
            return torch.zeros((), dtype=torch.float64, device=prob.device)
        return (prob * self.leave[w]).sum()


def propagate_dense(
    grid: SfrsGrid, p0: torch.Tensor, tables: torch.Tensor
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Reference: p(k+1) = sum_u Phi^u(k) p(k) over the full grid (eqs. phi_u, transition-t).

    ``p0``: [n_states]; ``tables``: [steps, nw, nu] (p_i^u(k) per velocity pair); returns the
    probability vectors after each step and the mass leaving the grid per step [steps].
    Successors are computed from the metric values with the paper's rule (nearest cell).
    """
    g = grid
    c = g.config
    dev = g.device
    f64 = torch.float64
    # metric axis values shaped to broadcast over [nx, ny, nvx, nvy]
    x = (c.x_m.min + torch.arange(g.nx, device=dev, dtype=f64) * c.x_m.step).view(-1, 1, 1, 1)
    y = (c.y_m.min + torch.arange(g.ny, device=dev, dtype=f64) * c.y_m.step).view(1, -1, 1, 1)
    vx = (c.vx_mps.min + torch.arange(g.nvx, device=dev, dtype=f64) * c.vx_mps.step).view(
        1, 1, -1, 1
    )
    vy = (c.vy_mps.min + torch.arange(g.nvy, device=dev, dtype=f64) * c.vy_mps.step).view(
        1, 1, 1, -1
    )
    dt = c.dt_s

    def snap(value: torch.Tensor, axis_min: float, axis_step: float) -> torch.Tensor:
        return torch.floor((value - axis_min) / axis_step + 0.5 + 1e-9).to(torch.int64)

    p = p0
    out: list[torch.Tensor] = []
    left = torch.zeros(tables.shape[0], dtype=f64, device=dev)
    for k in range(tables.shape[0]):
        nxt = torch.zeros_like(p)
        for u in range(g.nu):
            ax, ay = float(g.input_ax[u]), float(g.input_ay[u])
            vxn = vx + ax * dt
            vyn = vy + ay * dt
            cx = (x + (vx + vxn) * dt / 2.0 - c.x_m.min) / c.x_m.step  # [nx, 1, nvx, 1] cells
            cy = (y + (vy + vyn) * dt / 2.0 - c.y_m.min) / c.y_m.step  # [1, ny, 1, nvy]
            jvx = snap(vxn, c.vx_mps.min, c.vx_mps.step)
            jvy = snap(vyn, c.vy_mps.min, c.vy_mps.step)
            column = tables[k][:, u].view(1, 1, g.nvx, g.nvy)  # p_i^u(k), eq. (u)
            q_u = (p.view(g.nx, g.ny, g.nvx, g.nvy) * column).flatten()
            if g.split_positions:
                lx = torch.floor(cx + 1e-9)
                ly = torch.floor(cy + 1e-9)
                fx = (cx - lx).clamp(0.0, 1.0)
                fy = (cy - ly).clamp(0.0, 1.0)
                fx = torch.where(fx < 1e-9, 0.0, fx)
                fy = torch.where(fy < 1e-9, 0.0, fy)
                combos = [
                    (lx.to(torch.int64) + bx, ly.to(torch.int64) + by,
                     (fx if bx else 1.0 - fx) * (fy if by else 1.0 - fy))
                    for bx in (0, 1) for by in (0, 1)
                ]
            else:
                one = torch.ones((), dtype=f64, device=dev)
                combos = [(torch.floor(cx + 0.5 + 1e-9).to(torch.int64),
                           torch.floor(cy + 0.5 + 1e-9).to(torch.int64), one)]
            for jx, jy, share in combos:
                inside = (
                    (jx >= 0) & (jx < g.nx) & (jy >= 0) & (jy < g.ny)
                    & (jvx >= 0) & (jvx < g.nvx) & (jvy >= 0) & (jvy < g.nvy)
                ).flatten()
                j = (((jx * g.ny + jy) * g.nvx + jvx) * g.nvy + jvy).flatten()
                q = q_u * torch.broadcast_to(share, (g.nx, g.ny, g.nvx, g.nvy)).flatten()
                left[k] += (q * ~inside).sum()
                nxt.index_add_(0, j[inside], q[inside])
        p = nxt
        out.append(p)
    return out, left
