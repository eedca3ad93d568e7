from __future__ import annotations

import math

import numpy as np
import pytest

from vagn.errors import VagnError
from vagn.ingest.tf import TfBuffer


def q_yaw(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def test_chain_interpolation_and_inverse() -> None:
    tf = TfBuffer(tolerance_s=0.1)
    tf.add("map", "odom", 0, np.array([1.0, 0.0, 0.0]), q_yaw(0.0), static=False)
    tf.add("map", "odom", 10**9, np.array([3.0, 0.0, 0.0]), q_yaw(math.pi / 2), static=False)
    tf.add("odom", "base_link", 0, np.zeros(3), q_yaw(0.0), static=True)
    tf.add("base_link", "laser", 0, np.array([0.5, 0.0, 0.0]), q_yaw(0.0), static=True)
    m = tf.lookup("map", "laser", 5 * 10**8)  # halfway: x = 2, yaw = 45°
    p = m @ np.array([0.0, 0.0, 0.0, 1.0])
    assert p[:2] == pytest.approx([2.0 + 0.5 * math.cos(math.pi / 4), 0.5 * math.sin(math.pi / 4)])
    back = tf.lookup("laser", "map", 5 * 10**8)
    assert back @ m == pytest.approx(np.eye(4))
    # extrapolation within the tolerance holds the end value; beyond it fails clearly
    assert tf.lookup("map", "odom", 10**9 + 5 * 10**7)[0, 3] == pytest.approx(3.0)
    with pytest.raises(VagnError, match="no transform map→odom"):
        tf.lookup("map", "odom", 2 * 10**9)
    with pytest.raises(VagnError, match="no transform between"):
        tf.lookup("map", "camera", 0)
