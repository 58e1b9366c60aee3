"""The policy API refuses implausible observations with a ValueError that names the likely mistake."""

import numpy as np
import pytest

from etn import geometry
from etn.policy import validate_observation


def _obs():
    depth = np.zeros((320, 160), np.float32)
    depth[100:120, 50:70] = 0.04  # a block on the table
    return {"color": np.zeros((320, 160, 3), np.uint8), "depth": depth,
            "pixel_size": geometry.PIXEL_SIZE, "bounds": geometry.BOUNDS.copy()}


def test_a_plausible_observation_passes():
    validate_observation(_obs())


@pytest.mark.parametrize("change, message", [
    (lambda o: o.update(depth=np.full((320, 160), -1.0, np.float32)), "below the table.*negated"),
    (lambda o: o.update(depth=-o["depth"] - 0.02), "below the table.*negated"),
    (lambda o: o["depth"].__setitem__((5, 5), 1e30), "above the workspace top"),
    (lambda o: o.update(depth=o["depth"] * 1000), "millimetres"),
    (lambda o: o.update(depth=o["depth"] + 0.75), "measured from the table top"),
    (lambda o: o.update(depth=o["depth"] - 0.05), "below the table"),
    (lambda o: o.update(bounds=np.array([[0.25, 0.75], [-0.5, 0.5], [5.0, -5.0]])), "min < max"),
    (lambda o: o.update(bounds=np.array([[0.25, 0.75], [-0.5, 0.5], [0.0, np.inf]])), "finite"),
    (lambda o: o.update(bounds=[[0.25, 0.75]]), r"shape \(3, 2\)"),
    (lambda o: o.update(bounds="workspace"), "bounds must be"),
    (lambda o: o.pop("pixel_size"), "missing 'pixel_size'"),
    (lambda o: o.pop("bounds"), "missing 'bounds'"),
    (lambda o: o.update(pixel_size=None), "pixel_size must be a number"),
    (lambda o: o.update(pixel_size=[0.003125, 0.003125]), "pixel_size must be a number"),
    (lambda o: o.update(pixel_size="3mm"), "pixel_size must be a number"),
    (lambda o: o.update(pixel_size=-0.003125), "positive"),
    (lambda o: o.update(pixel_size=0.005), "does not match"),
])
def test_implausible_fields_are_value_errors(change, message):
    obs = _obs()
    change(obs)
    with pytest.raises(ValueError, match=message):
        validate_observation(obs)
