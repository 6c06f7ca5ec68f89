"""Input probabilities: eqs. (u), (u-assist), (u-betas-assist) and prediction validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from reach_risk_ros.core.sfrs.bvn import rectangle_probabilities
from reach_risk_ros.core.sfrs.errors import PredictionError
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.inputs import (
    mixture_input_probabilities,
    mixture_mean,
    mode_cell_probabilities,
    normalised_input_table,
    prediction_tensor,
)
from reach_risk_ros.core.types import AccelPrediction, Maneuver, ManeuverAccel

from .conftest import make_prediction

BETAS = (1 / 3, 0.5, 1.0, 2.0, 3.0)


def test_mixture_is_the_weighted_sum_of_cell_integrals(paper_grid: SfrsGrid) -> None:
    pred = make_prediction()
    params = prediction_tensor(pred, 5, 0.4, paper_grid.device)
    cells = mode_cell_probabilities(params, paper_grid, BETAS)
    belief = torch.tensor([0.1, 0.2, 0.3, 0.25, 0.15], dtype=torch.float64)
    ptilde = mixture_input_probabilities(params, cells, belief)
    assert ptilde.shape == (5, 63)
    # step 2 by hand: sum_m sum_beta lambda_m b(beta) int f_m(beta)
    want = torch.zeros(63, dtype=torch.float64)
    for mode in pred.modes:
        for b, beta in zip(belief, BETAS, strict=True):
            f = lambda v: torch.tensor(v, dtype=torch.float64)  # noqa: E731
            rect = rectangle_probabilities(
                paper_grid.edges_ax, paper_grid.edges_ay, mu_x=f(mode.mu_ax[2]),
                mu_y=f(mode.mu_ay[2]), sigma_x=f(mode.sigma_ax[2] * beta),
                sigma_y=f(mode.sigma_ay[2] * beta), rho=f(mode.rho[2]),
            )
            want += mode.probability[2] * b * rect.flatten()
    torch.testing.assert_close(ptilde[2], want, rtol=0, atol=1e-15)
    assert float(ptilde.sum(dim=1).sub(1).abs().max()) < 1e-13


def test_table_is_normalised_over_admissible_inputs(paper_grid: SfrsGrid) -> None:
    params = prediction_tensor(make_prediction(), 5, 0.4, paper_grid.device)
    ptilde = mixture_input_probabilities(
        params, mode_cell_probabilities(params, paper_grid, (1.0,)),
        torch.ones(1, dtype=torch.float64),
    )
    mean_ax, mean_ay = mixture_mean(params)
    table = normalised_input_table(paper_grid, ptilde, mean_ax, mean_ay)
    assert table.shape == (5, paper_grid.nw, 63)
    torch.testing.assert_close(table.sum(dim=2), torch.ones(5, paper_grid.nw,
                                                              dtype=torch.float64))
    assert float(table[:, ~paper_grid.admissible].abs().max()) == 0.0
    # eq. (u): ratio of two admissible inputs equals the ratio of their ptilde
    w, u1, u2 = 700, 30, 31
    assert bool(paper_grid.admissible[w, u1] and paper_grid.admissible[w, u2])
    assert float(table[0, w, u1] / table[0, w, u2]) == pytest.approx(
        float(ptilde[0, u1] / ptilde[0, u2]), rel=1e-12)


def test_small_beta_concentrates_on_the_nearest_input(paper_grid: SfrsGrid) -> None:
    pred = make_prediction(modes=((Maneuver.KEEP, 1.0, 0.9, -0.6, 0.5, 0.3, 0.4),))
    params = prediction_tensor(pred, 5, 0.4, paper_grid.device)
    cells = mode_cell_probabilities(params, paper_grid, (0.01, 100.0))
    nearest = 6 * paper_grid.nay + 2  # ax = 1, ay = -0.5
    assert (paper_grid.input_ax[nearest], paper_grid.input_ay[nearest]) == (1.0, -0.5)
    assert float(cells[0, 0, 0, nearest]) == pytest.approx(1.0, abs=1e-12)
    # a huge beta spreads the mass onto the open outermost cells
    assert float(cells[0, 0, 1, nearest]) < 0.01


def test_degenerate_prediction_with_inadmissible_mean_takes_nearest_admissible(
    paper_grid: SfrsGrid,
) -> None:
    pred = make_prediction(modes=((Maneuver.KEEP, 1.0, 3.0, 0.0, 0.0, 0.0, 0.0),))
    params = prediction_tensor(pred, 5, 0.4, paper_grid.device)
    ptilde = mixture_input_probabilities(
        params, mode_cell_probabilities(params, paper_grid, (1.0,)),
        torch.ones(1, dtype=torch.float64))
    table = normalised_input_table(paper_grid, ptilde, *mixture_mean(params))
    w40 = (paper_grid.nvx - 1) * paper_grid.nvy + 12  # vx = 40: 3 m/s^2 is not admissible
    u = int(table[0, w40].argmax())
    assert float(table[0, w40, u]) == 1.0
    assert (paper_grid.input_ax[u], paper_grid.input_ay[u]) == (0.0, 0.0)  # v' stays on grid
    w30 = 25 * paper_grid.nvy + 12
    u30 = int(table[0, w30].argmax())
    assert (paper_grid.input_ax[u30], float(table[0, w30, u30])) == (3.0, 1.0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"sigma_ax": (-1.0,) * 5}, "negative"),
        ({"rho": (1.5,) * 5}, "rho"),
        ({"mu_ax": (math.nan,) * 5}, "not finite"),
        ({"probability": (0.0,) * 5}, "sum to 0"),
        ({"mu_ay": (0.0,) * 3}, "fewer than 5 steps"),
    ],
)
def test_malformed_predictions_are_rejected(
    paper_grid: SfrsGrid, change: dict[str, tuple[float, ...]], message: str
) -> None:
    pred = make_prediction(modes=((Maneuver.KEEP, 1.0, 0.0, 0.0, 1.0, 0.5, 0.0),))
    bad = dataclasses.replace(pred, modes=(dataclasses.replace(pred.modes[0], **change),))
    with pytest.raises(PredictionError, match=message):
        prediction_tensor(bad, 5, 0.4, paper_grid.device)


def test_probabilities_whose_sum_overflows_are_rejected(paper_grid: SfrsGrid) -> None:
    """Two finite weights of 1e308 sum to inf: normalised they were all 0, and the vehicle
    came out ESTIMATED with P_col 0."""
    pred = make_prediction(modes=((Maneuver.KEEP, 1e308, 0.0, 0.0, 1.0, 0.5, 0.0),
                                  (Maneuver.LEFT, 1e308, 0.0, 0.5, 1.0, 0.5, 0.0)))
    with pytest.raises(PredictionError, match="sum to infinity"):
        prediction_tensor(pred, 5, 0.4, paper_grid.device)


def test_prediction_dt_and_modes_are_checked(paper_grid: SfrsGrid) -> None:
    with pytest.raises(PredictionError, match="differs from the SFRS step"):
        prediction_tensor(make_prediction(dt_s=0.2), 5, 0.4, paper_grid.device)
    with pytest.raises(PredictionError, match="no modes"):
        prediction_tensor(make_prediction(modes=()), 5, 0.4, paper_grid.device)


def test_maneuver_probabilities_are_renormalised(paper_grid: SfrsGrid) -> None:
    pred = make_prediction(modes=(
        (Maneuver.KEEP, 2.0, 0.0, 0.0, 1.0, 0.5, 0.0),
        (Maneuver.LEFT, 2.0, 0.0, 0.5, 1.0, 0.5, 0.0),
    ))
    params = prediction_tensor(pred, 5, 0.4, paper_grid.device)
    torch.testing.assert_close(params[0], torch.full((2, 5), 0.5, dtype=torch.float64))


def test_vanishing_admissible_mass_takes_the_nearest_input(paper_grid: SfrsGrid) -> None:
    """A lateral sigma of 0.008 m/s^2 leaves the steering-limited velocity pairs (|vy| near
    the heading bound) about 1e-300 of admissible mass: eq. (u) must not renormalise that
    rounding noise but take the nearest admissible input, in every path alike."""
    from reach_risk_ros.core.sfrs.inputs import (
        ADMISSIBLE_MASS_FLOOR,
        input_tables,
        psrs_input_tables,
    )

    pred = make_prediction(modes=((Maneuver.KEEP, 1.0, 0.0, 0.0, 0.8, 0.008, 0.5),))
    params = prediction_tensor(pred, 5, 0.4, paper_grid.device)
    belief = torch.ones(1, dtype=torch.float64)
    fast = psrs_input_tables(paper_grid, params, (1.0,), belief, compiled=True)
    ref = psrs_input_tables(paper_grid, params, (1.0,), belief, compiled=False)
    total = ref.ptilde @ paper_grid.admissible_f64.T
    tiny = (total > 0) & (total <= ADMISSIBLE_MASS_FLOOR)
    assert bool(tiny.any())  # the case exists on the paper grid
    a, b = fast.dense(paper_grid), ref.dense(paper_grid)
    torch.testing.assert_close(a, b, rtol=0, atol=1e-13)
    k, w = tiny.nonzero()[0].tolist()
    assert sorted(b[k, w].tolist())[-1] == 1.0  # one-hot: the nearest admissible input
    assert set(input_tables(paper_grid, ref.ptilde, ref.mean_ax, ref.mean_ay).explicit) == set(
        fast.explicit)


def test_per_beta_mixture_compiled_equals_torch(paper_grid: SfrsGrid) -> None:
    """The belief update's per-beta input probabilities: compiled kernel == torch path."""
    from reach_risk_ros.core.sfrs.inputs import maneuver_mixture_per_beta

    pred = make_prediction(modes=((Maneuver.KEEP, 0.6, -0.5, 0.1, 1.0, 0.4, 0.3),
                                  (Maneuver.LEFT, 0.3, 0.5, 0.9, 0.8, 0.3, -0.95),
                                  (Maneuver.RIGHT, 0.1, 0.0, -0.6, 0.0, 0.3, 0.0)))
    params = prediction_tensor(pred, 5, 0.4, paper_grid.device)[:, :, :2].contiguous()
    betas = (1 / 3, 0.5, 1.0, 2.0, 3.0)
    fast = maneuver_mixture_per_beta(paper_grid, params, betas)
    ref = maneuver_mixture_per_beta(paper_grid, params, betas, compiled=False)
    assert fast.shape == (2, 5, paper_grid.nu)
    torch.testing.assert_close(fast, ref, rtol=0, atol=1e-14)
    torch.testing.assert_close(fast.sum(-1), torch.ones(2, 5, dtype=torch.float64), rtol=0,
                               atol=1e-12)


def _reference_tensor(prediction: AccelPrediction, steps: int, keep_extra: bool) -> np.ndarray:
    """prediction_tensor as it was before its checks were compiled (issue 14): numpy
    reductions, the same messages; the reference of the test below."""
    fields = ("probability", "mu_ax", "mu_ay", "sigma_ax", "sigma_ay", "rho")
    values = [[getattr(mode, f) for f in fields] for mode in prediction.modes]
    lengths = [len(v) for row in values for v in row]
    if min(lengths) < steps:
        raise PredictionError("fewer than steps")
    keep = min(lengths) if keep_extra else steps
    values = [[v[:keep] for v in row] for row in values]
    t = np.ascontiguousarray(np.array(values, dtype=np.float64).transpose(1, 0, 2))
    if not bool(np.isfinite(t).all()):
        raise PredictionError(f"prediction for object {prediction.object_id} is not finite")
    if float(t[0].min()) < 0 or float(t[3:5].min()) < 0:
        raise PredictionError("negative maneuver probability or sigma in prediction")
    if float(np.abs(t[5]).max()) > 1.0:
        raise PredictionError("correlation |rho| > 1 in prediction")
    with np.errstate(over="ignore"):
        total = t[0].sum(axis=0)
    if float(total.min()) <= 0:
        raise PredictionError("maneuver probabilities of a step sum to 0")
    if not bool(np.isfinite(total).all()):
        raise PredictionError("maneuver probabilities of a step sum to infinity")
    t[0] = t[0] / total
    return t


@pytest.mark.parametrize("seed", range(4))
def test_compiled_validation_gives_the_numpy_checks_bits_and_messages(seed: int) -> None:
    """Seeded predictions, many of them broken in one or several ways at once (NaN, inf,
    negative, |rho| > 1, zero or overflowing probability sums, uneven lengths, -0.0,
    subnormals, huge weights): the same tensor bit for bit, or the same first message."""
    rng = np.random.default_rng(seed)
    special = (math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, 1e308, -1e-300, 1.0000001)
    outcomes = {"same tensor": 0, "same error": 0}
    for _ in range(400):
        modes = []
        for m in range(int(rng.integers(1, 7))):
            fields = []
            for f in range(6):
                n = int(rng.choice((5, 5, 5, 6, 8, 4)))
                v = rng.uniform(0.0, 2.0, n) if f in (0, 3, 4) else rng.uniform(-1.0, 1.0, n)
                if f == 0 and rng.random() < 0.3:
                    v = v * float(rng.choice((1e300, 1e-320, 0.0)))
                if rng.random() < 0.04:
                    v[int(rng.integers(n))] = float(rng.choice(special))
                fields.append(tuple(float(x) for x in v))
            modes.append(ManeuverAccel(Maneuver(m % 3), *fields))
        prediction = AccelPrediction(int(rng.integers(100)), 0.4, tuple(modes))
        keep_extra = bool(rng.random() < 0.5)
        expected: np.ndarray | str
        try:
            expected = _reference_tensor(prediction, 4, keep_extra)
        except PredictionError as err:
            expected = str(err)
        if isinstance(expected, str):
            with pytest.raises(PredictionError) as got:
                prediction_tensor(prediction, 4, 0.4, torch.device("cpu"), keep_extra=keep_extra)
            assert str(got.value) == expected or "fewer than" in str(got.value)
            outcomes["same error"] += 1
            continue
        actual = prediction_tensor(prediction, 4, 0.4, torch.device("cpu"), keep_extra=keep_extra)
        assert actual.numpy().tobytes() == expected.tobytes()
        outcomes["same tensor"] += 1
    assert min(outcomes.values()) > 40, outcomes
