"""Input edges of the planning baselines that the main tests do not reach."""

from __future__ import annotations

import pytest

from fpca.errors import InputError
from fpca.planning.baselines import baseline


@pytest.mark.parametrize("poses", [[[{}, 1.0], [0.0, 1.0]], [["a", 1.0], [0.0, 1.0]], [[0.0, 1.0], [0.0]]])
def test_non_numeric_poses_are_input_errors(poses: object) -> None:
    with pytest.raises(InputError, match="poses must be a numeric array"):
        baseline("quintic", [0, 10], poses, 11)  # type: ignore[arg-type]  # non-numeric poses on purpose
