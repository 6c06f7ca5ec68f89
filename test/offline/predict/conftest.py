"""The predictor tests' toy recordings and one-thread torch, shared with test/core/predict."""

from test.core.predict.conftest import (  # noqa: F401  (fixtures are found by name)
    _one_thread,
    make_toy_recording,
    toy_factory,
    toy_recording,
)
