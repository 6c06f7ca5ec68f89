"""The mean-offset SFRS kernel, rewritten for speed (issue 14): the same sums as
``moments._propagate_means``, in the same order, so that its outputs are bit for bit those of
that kernel (``test_mean_kernel.py``; both are compared with the torch path to 1e-12).

What is rewritten (the arithmetic of every pair (source state, input) is unchanged):

* **Per step and input, once** (not once per pair): abar dt^2 / 2, abar dt and the input's
  covariance terms s^2 dt^4 / 4, s^2 dt^3 / 2, s^2 dt^2 of eq. (propagate) (module docstring
  of ``moments.py``), and the linear-index offset shift_vx nvy + shift_vy of its velocity
  cell.
* **Per source, once**: the source parts of eq. (propagate), x + v dt and Cpp + 2 dt Cpv +
  dt^2 Cvv, Cpv + dt Cvv (each pair's value is source part + input part, which is how the
  reference kernel's left-to-right evaluation groups them, so nothing is rounded differently).
* **Per velocity cell and step, once**: the list of the inputs a heavy source of that cell
  moves with (admissible and above the pruning cut, ascending u as in the reference); the
  inner loop runs over that list instead of testing all 63 inputs per source.
* The successor's state index is the source's position block plus the source's velocity index
  plus the input's offset; cell centres come from tables (the same ``min + i * step``).
* Scalars instead of a scratch array for the next moments (``nxt``) and the last step's
  moments, so they stay in registers.
* Position cells: a power-of-two step (the shipped 2 m and 1 m) has an exact inverse, so
  (p - min) / step is computed as (p - min) * (1 / step), the same number without a division.
* Last step, P_col: a box that cannot reach H (mean + cap <= lo or mean - cap >= hi, along
  either axis) has a share of exactly 0 in ``_axis_share``, so it is not evaluated; per source
  the same test on the range of its successors' means skips all of them at once (floating
  addition is monotone, so the bound holds for every rounded mean).
* The accumulators of a step are dense rows in first-touch order (``slot`` maps a state to
  its row), the order in which the reference reads them back.

Measured (``reach-risk bench sfrs``, the ``mean_offset_*`` figures): README, Performance.
The light-state collapse, the nearest-input fallback and the merge of the masses that meet in
one state are those of the reference, unchanged.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.moments import LIGHT_MASS, PRUNE_SHARE, _axis_share


# error_model="numpy": IEEE division without the zero-divisor checks (same results)
@njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[untyped-decorator]
def propagate_means_fast(  # noqa: PLR0917 (one compiled loop, positional)
    start: NDArray[np.float64],
    axes: NDArray[np.float64],
    shape: NDArray[np.int64],
    shift_vx: NDArray[np.int64],
    shift_vy: NDArray[np.int64],
    admissible: NDArray[np.float64],
    ptilde: NDArray[np.float64],
    accel: NDArray[np.float64],
    fallback: NDArray[np.float64],
    region: NDArray[np.float64],
    acc: NDArray[np.float64],
    slot: NDArray[np.int64],
    touched: NDArray[np.int64],
    w_list: NDArray[np.int64],
    out_positions: NDArray[np.float64],
    out_left: NDArray[np.float64],
    out_hit: NDArray[np.float64],
    out_moments: NDArray[np.float64],
) -> None:
    """``moments._propagate_means`` (its docstring: arguments, state rows, outputs) with the
    rewrites of this module's docstring. Scratch: ``acc`` [n_states, 11] (zero on entry and
    exit), used densely: row r holds the state ``touched[r]`` of the step being built;
    ``slot`` [n_states] int64 (-1 on entry and exit): the row of a state, -1 where it has none
    yet; ``touched`` [n_states]; ``w_list`` [nw, nu] int64 (any content)."""
    nx, ny, nvx, nvy = shape[0], shape[1], shape[2], shape[3]
    x_min, x_step, y_min, y_step = axes[0], axes[1], axes[2], axes[3]
    vx_min, vx_step, vy_min, vy_step, dt = axes[4], axes[5], axes[6], axes[7], axes[8]
    nu = ptilde.shape[1]
    steps = ptilde.shape[0]
    nw = nvx * nvy
    # a position step that is a power of two has an exact inverse: multiply, do not divide
    x_inv = 1.0 / x_step
    y_inv = 1.0 / y_step
    x_pow2 = math.frexp(x_step)[0] == 0.5
    y_pow2 = math.frexp(y_step)[0] == 0.5
    w_step = np.full(nw, -1, np.int64)
    w_total = np.empty(nw)
    w_only = np.empty(nw, np.int64)
    w_count = np.zeros(nw, np.int64)
    w_row = np.zeros((nw, 5))  # collapsed row: staying share, mean ax, ay, var ax, ay
    floor = fallback[0]
    step_ax = fallback[1]
    step_ay = fallback[2]
    # cell centres, as the reference computes them (min + index * step)
    xc = np.empty(nx)
    for i in range(nx):
        xc[i] = x_min + i * x_step
    yc = np.empty(ny)
    for i in range(ny):
        yc[i] = y_min + i * y_step
    vxc = np.empty(nvx)
    for i in range(nvx):
        vxc[i] = vx_min + i * vx_step
    vyc = np.empty(nvy)
    for i in range(nvy):
        vyc[i] = vy_min + i * vy_step
    dw = np.empty(nu, np.int64)
    for u in range(nu):
        dw[u] = shift_vx[u] * nvy + shift_vy[u]
    # per-input terms of eq. (propagate) of the current step
    hx_u = np.empty(nu)
    vx_u = np.empty(nu)
    cxx_u = np.empty(nu)
    cxv_u = np.empty(nu)
    cvv_u = np.empty(nu)
    hy_u = np.empty(nu)
    vy_u = np.empty(nu)
    cyy_u = np.empty(nu)
    cyv_u = np.empty(nu)
    cww_u = np.empty(nu)
    src_i = np.empty(1, np.int64)
    src = np.empty((1, 11))
    src_i[0] = int(start[0])
    for c in range(11):
        src[0, c] = start[1 + c]
    n_src = 1
    for k in range(steps):
        for u in range(nu):
            a = accel[0, k, u]
            s2 = accel[2, k, u]
            hx_u[u] = a * dt * dt / 2.0
            vx_u[u] = a * dt
            cxx_u[u] = s2 * dt**4 / 4.0
            cxv_u[u] = s2 * dt**3 / 2.0
            cvv_u[u] = s2 * dt * dt
            a = accel[1, k, u]
            s2 = accel[3, k, u]
            hy_u[u] = a * dt * dt / 2.0
            vy_u[u] = a * dt
            cyy_u[u] = s2 * dt**4 / 4.0
            cyv_u[u] = s2 * dt**3 / 2.0
            cww_u[u] = s2 * dt * dt
        hx_lo = hx_u[0]
        hx_hi = hx_u[0]
        hy_lo = hy_u[0]
        hy_hi = hy_u[0]
        for u in range(nu):
            hx_lo = min(hx_lo, hx_u[u])
            hx_hi = max(hx_hi, hx_u[u])
            hy_lo = min(hy_lo, hy_u[u])
            hy_hi = max(hy_hi, hy_u[u])
        n_t = 0
        left = 0.0
        last = k == steps - 1
        ex, ey, hx, hy, cap_x, cap_y = (region[k, 0], region[k, 1], region[k, 2],
                                        region[k, 3], region[k, 4], region[k, 5])
        lo_x = ex - hx
        hi_x = ex + hx
        lo_y = ey - hy
        hi_y = ey + hy
        hit = 0.0
        # the last step's moments, in registers (out_moments[k] is 0 on entry)
        mo0 = out_moments[k, 0]
        mo1 = out_moments[k, 1]
        mo2 = out_moments[k, 2]
        mo3 = out_moments[k, 3]
        mo4 = out_moments[k, 4]
        for s in range(n_src):
            idx = src_i[s]
            p = src[s, 0]
            w = idx % nw
            pos = idx // nw
            ix = pos // ny
            iy = pos % ny
            ivx = w // nvy
            ivy = w % nvy
            x = x_min + ix * x_step + src[s, 1]
            vx = vx_min + ivx * vx_step + src[s, 2]
            y = y_min + iy * y_step + src[s, 6]
            vy = vy_min + ivy * vy_step + src[s, 7]
            if w_step[w] != k:  # the eq. (u) row of this velocity pair at this step, once
                w_step[w] = k
                total = 0.0
                for u in range(nu):
                    total += admissible[w, u] * ptilde[k, u]
                only = -1
                if total <= floor:  # nearest admissible input to the mixture mean (beta -> 0)
                    best = math.inf
                    mx = fallback[3 + k]
                    my = fallback[3 + steps + k]
                    for u in range(nu):
                        if admissible[w, u] > 0.0:
                            dax = (fallback[3 + 2 * steps + u] - mx) / step_ax
                            day = (fallback[3 + 2 * steps + nu + u] - my) / step_ay
                            d = dax * dax + day * day
                            if d < best:
                                best = d
                                only = u
                    w_count[w] = 0
                else:
                    cut = total * PRUNE_SHARE
                    kept = 0.0
                    st = 0.0
                    m_ax = 0.0
                    m_ay = 0.0
                    q_ax = 0.0
                    q_ay = 0.0
                    for u in range(nu):
                        if admissible[w, u] > 0.0 and ptilde[k, u] > cut:
                            pu = ptilde[k, u]
                            kept += pu
                            jvx = ivx + shift_vx[u]
                            jvy = ivy + shift_vy[u]
                            if 0 <= jvx < nvx and 0 <= jvy < nvy:  # the collapsed row
                                st += pu
                                m_ax += pu * accel[0, k, u]
                                m_ay += pu * accel[1, k, u]
                                q_ax += pu * (accel[2, k, u] + accel[0, k, u] ** 2)
                                q_ay += pu * (accel[3, k, u] + accel[1, k, u] ** 2)
                    total = kept
                    w_row[w, 0] = st / total
                    if st > 0.0:
                        w_row[w, 1] = m_ax / st
                        w_row[w, 2] = m_ay / st
                        w_row[w, 3] = max(q_ax / st - w_row[w, 1] ** 2, 0.0)
                        w_row[w, 4] = max(q_ay / st - w_row[w, 2] ** 2, 0.0)
                    # the inputs a heavy source moves with (the reference's second cut is
                    # taken on the kept total)
                    cut = total * PRUNE_SHARE
                    n = 0
                    for u in range(nu):
                        if admissible[w, u] != 0.0 and ptilde[k, u] > cut:
                            w_list[w, n] = u
                            n += 1
                    w_count[w] = n
                w_total[w] = total
                w_only[w] = only
            total = w_total[w]
            only = w_only[w]
            if only >= 0 or p < LIGHT_MASS:
                # one move: the fallback input or the light state's collapsed row
                if only >= 0:
                    q = p
                    u = only
                    ax = fallback[3 + 2 * steps + u]
                    ay = fallback[3 + 2 * steps + nu + u]
                    sx2 = 0.0
                    sy2 = 0.0
                    jvx = ivx + shift_vx[u]
                    jvy = ivy + shift_vy[u]
                    if jvx < 0 or jvx >= nvx or jvy < 0 or jvy >= nvy:
                        left += q
                        continue
                else:
                    q = p * w_row[w, 0]
                    left += p - q
                    if q <= 0.0:
                        continue
                    ax = w_row[w, 1]
                    ay = w_row[w, 2]
                    sx2 = w_row[w, 3]
                    sy2 = w_row[w, 4]
                cxx = src[s, 3]
                cxv = src[s, 4]
                cvv = src[s, 5]
                cyy = src[s, 8]
                cyv = src[s, 9]
                cww = src[s, 10]
                n0 = x + vx * dt + ax * dt * dt / 2.0
                n1 = vx + ax * dt
                n2 = cxx + 2.0 * dt * cxv + dt * dt * cvv + sx2 * dt**4 / 4.0
                n3 = cxv + dt * cvv + sx2 * dt**3 / 2.0
                n4 = cvv + sx2 * dt * dt
                n5 = y + vy * dt + ay * dt * dt / 2.0
                n6 = vy + ay * dt
                n7 = cyy + 2.0 * dt * cyv + dt * dt * cww + sy2 * dt**4 / 4.0
                n8 = cyv + dt * cww + sy2 * dt**3 / 2.0
                n9 = cww + sy2 * dt * dt
                if only < 0:  # the velocity cell nearest the mean next velocity
                    jvx = min(max(math.floor((n1 - vx_min) / vx_step + 0.5), 0), nvx - 1)
                    jvy = min(max(math.floor((n6 - vy_min) / vy_step + 0.5), 0), nvy - 1)
                jx = math.floor((n0 - x_min) / x_step + 0.5)
                jy = math.floor((n5 - y_min) / y_step + 0.5)
                if jx < 0 or jx >= nx or jy < 0 or jy >= ny:
                    left += q
                    continue
                if last:
                    out_positions[k, jx * ny + jy] += q
                    hit += q * (_axis_share(n0, n2, lo_x, hi_x, cap_x)
                                * _axis_share(n5, n7, lo_y, hi_y, cap_y))
                    mo0 += q
                    mo1 += q * n0
                    mo2 += q * n5
                    mo3 += q * (n0 * n0 + n2)
                    mo4 += q * (n5 * n5 + n7)
                    continue
                j = ((jx * ny + jy) * nvx + jvx) * nvy + jvy
                r = slot[j]
                if r < 0:
                    r = n_t
                    slot[j] = r
                    touched[n_t] = j
                    n_t += 1
                dx = n0 - xc[jx]
                dvx = n1 - vxc[jvx]
                dy = n5 - yc[jy]
                dvy = n6 - vyc[jvy]
                acc[r, 0] += q
                acc[r, 1] += q * dx
                acc[r, 2] += q * dvx
                acc[r, 3] += q * (n2 + dx * dx)
                acc[r, 4] += q * (n3 + dx * dvx)
                acc[r, 5] += q * (n4 + dvx * dvx)
                acc[r, 6] += q * dy
                acc[r, 7] += q * dvy
                acc[r, 8] += q * (n7 + dy * dy)
                acc[r, 9] += q * (n8 + dy * dvy)
                acc[r, 10] += q * (n9 + dvy * dvy)
                continue
            # a heavy source: every listed input
            cxx = src[s, 3]
            cxv = src[s, 4]
            cvv = src[s, 5]
            cyy = src[s, 8]
            cyv = src[s, 9]
            cww = src[s, 10]
            bx = x + vx * dt
            by = y + vy * dt
            sxx = cxx + 2.0 * dt * cxv + dt * dt * cvv
            sxv = cxv + dt * cvv
            syy = cyy + 2.0 * dt * cyv + dt * dt * cww
            syv = cyv + dt * cww
            # can any successor's box reach H (last step)? its means lie in bx + [hx_lo,
            # hx_hi], by + [hy_lo, hy_hi] (rounding is monotone); where not, every share is 0
            reach = not (bx + hx_hi + cap_x <= lo_x or bx + hx_lo - cap_x >= hi_x
                         or by + hy_hi + cap_y <= lo_y or by + hy_lo - cap_y >= hi_y)
            for e in range(w_count[w]):
                u = w_list[w, e]
                q = p * ptilde[k, u] / total
                jvx = ivx + shift_vx[u]
                jvy = ivy + shift_vy[u]
                if jvx < 0 or jvx >= nvx or jvy < 0 or jvy >= nvy:
                    left += q
                    continue
                n0 = bx + hx_u[u]
                n5 = by + hy_u[u]
                if x_pow2:
                    jx = math.floor((n0 - x_min) * x_inv + 0.5)
                else:
                    jx = math.floor((n0 - x_min) / x_step + 0.5)
                if y_pow2:
                    jy = math.floor((n5 - y_min) * y_inv + 0.5)
                else:
                    jy = math.floor((n5 - y_min) / y_step + 0.5)
                if jx < 0 or jx >= nx or jy < 0 or jy >= ny:
                    left += q
                    continue
                n2 = sxx + cxx_u[u]
                n7 = syy + cyy_u[u]
                if last:
                    out_positions[k, jx * ny + jy] += q
                    # the share is exactly 0 (adds nothing) where the box cannot reach H
                    if (reach and n0 + cap_x > lo_x and n0 - cap_x < hi_x
                            and n5 + cap_y > lo_y and n5 - cap_y < hi_y):
                        hit += q * (_axis_share(n0, n2, lo_x, hi_x, cap_x)
                                    * _axis_share(n5, n7, lo_y, hi_y, cap_y))
                    mo0 += q
                    mo1 += q * n0
                    mo2 += q * n5
                    mo3 += q * (n0 * n0 + n2)
                    mo4 += q * (n5 * n5 + n7)
                    continue
                n1 = vx + vx_u[u]
                n3 = sxv + cxv_u[u]
                n4 = cvv + cvv_u[u]
                n6 = vy + vy_u[u]
                n8 = syv + cyv_u[u]
                n9 = cww + cww_u[u]
                pos_j = jx * ny + jy
                j = pos_j * nw + w + dw[u]
                r = slot[j]
                if r < 0:
                    r = n_t
                    slot[j] = r
                    touched[n_t] = j
                    n_t += 1
                dx = n0 - xc[jx]
                dvx = n1 - vxc[jvx]
                dy = n5 - yc[jy]
                dvy = n6 - vyc[jvy]
                acc[r, 0] += q
                acc[r, 1] += q * dx
                acc[r, 2] += q * dvx
                acc[r, 3] += q * (n2 + dx * dx)
                acc[r, 4] += q * (n3 + dx * dvx)
                acc[r, 5] += q * (n4 + dvx * dvx)
                acc[r, 6] += q * dy
                acc[r, 7] += q * dvy
                acc[r, 8] += q * (n7 + dy * dy)
                acc[r, 9] += q * (n8 + dy * dvy)
                acc[r, 10] += q * (n9 + dvy * dvy)
        out_left[k] = left
        if last:
            out_hit[k] = hit
            out_moments[k, 0] = mo0
            out_moments[k, 1] = mo1
            out_moments[k, 2] = mo2
            out_moments[k, 3] = mo3
            out_moments[k, 4] = mo4
            break
        src_i = np.empty(n_t, np.int64)
        src = np.empty((n_t, 11))
        for t in range(n_t):
            j = touched[t]
            p = acc[t, 0]
            src_i[t] = j
            src[t, 0] = p
            inv = 1.0 / p if p > 0.0 else 0.0
            for o in (1, 6):  # x block, y block: means, then central moments
                mp = acc[t, o] * inv
                mv = acc[t, o + 1] * inv
                src[t, o] = mp
                src[t, o + 1] = mv
                src[t, o + 2] = max(acc[t, o + 2] * inv - mp * mp, 0.0)
                src[t, o + 3] = acc[t, o + 3] * inv - mp * mv
                src[t, o + 4] = max(acc[t, o + 4] * inv - mv * mv, 0.0)
            for c in range(11):
                acc[t, c] = 0.0
            slot[j] = -1
            pos = j // nw
            jx = pos // ny
            jy = pos % ny
            out_positions[k, pos] += p
            x = x_min + jx * x_step + src[t, 1]
            y = y_min + jy * y_step + src[t, 6]
            hit += p * (_axis_share(x, src[t, 3], lo_x, hi_x, cap_x)
                        * _axis_share(y, src[t, 8], lo_y, hi_y, cap_y))
            out_moments[k, 0] += p
            out_moments[k, 1] += p * x
            out_moments[k, 2] += p * y
            out_moments[k, 3] += p * (x * x + src[t, 3])
            out_moments[k, 4] += p * (y * y + src[t, 8])
        out_hit[k] = hit
        n_src = n_t


@njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[untyped-decorator]
def cell_moments_compiled(  # noqa: PLR0917 (numba kernels take positional arrays)
    edges_x: NDArray[np.float64],
    edges_y: NDArray[np.float64],
    input_ax: NDArray[np.float64],
    input_ay: NDArray[np.float64],
    ptilde: NDArray[np.float64],
    m1x: NDArray[np.float64],
    m1y: NDArray[np.float64],
    m2x: NDArray[np.float64],
    m2y: NDArray[np.float64],
    abar_x: NDArray[np.float64],
    abar_y: NDArray[np.float64],
    var_x: NDArray[np.float64],
    var_y: NDArray[np.float64],
) -> None:
    """``moments.cell_moments`` in one compiled loop, the same operations per element (the
    same bits): abar = m1 / ptilde clipped into the cell (the cell centre ``input_ax`` /
    ``input_ay`` [nu] where ptilde <= 1e-300), var = m2 / ptilde - abar^2 clipped to [0,
    width^2 / 4] (0 there). ``edges_x`` [nax + 1], ``edges_y`` [nay + 1]; tables [steps, nu]."""
    nay = edges_y.shape[0] - 1
    steps, nu = ptilde.shape
    for s in range(steps):
        for u in range(nu):
            ix = u // nay
            iy = u - ix * nay
            lo_x, hi_x = edges_x[ix], edges_x[ix + 1]
            lo_y, hi_y = edges_y[iy], edges_y[iy + 1]
            p = ptilde[s, u]
            if p > 1e-300:
                ax = min(max(m1x[s, u] / p, lo_x), hi_x)
                ay = min(max(m1y[s, u] / p, lo_y), hi_y)
                wx = hi_x - lo_x
                wy = hi_y - lo_y
                abar_x[s, u] = ax
                abar_y[s, u] = ay
                var_x[s, u] = min(max(m2x[s, u] / p - ax * ax, 0.0), wx * wx / 4)
                var_y[s, u] = min(max(m2y[s, u] / p - ay * ay, 0.0), wy * wy / 4)
            else:
                abar_x[s, u] = input_ax[u]
                abar_y[s, u] = input_ay[u]
                var_x[s, u] = 0.0
                var_y[s, u] = 0.0
