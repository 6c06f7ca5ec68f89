"""The SFRS tests' grids and predictions, shared with test/core/sfrs."""

from test.core.sfrs.conftest import (  # noqa: F401  (fixtures are found by name)
    coarse_grid,
    coarse_settings,
    make_prediction,
    paper_grid,
)
