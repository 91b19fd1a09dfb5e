"""Shared scenes for the Python tests."""

import numpy as np
import pytest

import mote


def oscillator(k=1.0, length=1.0, m=1.0, c=0.0, x0=0.1):
    """One particle on a spring to a pinned anchor along x, released from rest at x0 from its
    rest length: w = sqrt(k / (l m))."""
    scene = mote.Scene()
    scene.add_particles([[0.0, 0.0, 0.0], [length + x0, 0.0, 0.0]], masses=[1.0, m])
    scene.pin(0)
    scene.add_springs([[0, 1]], stiffness=k, damping=c, rest_lengths=length)
    return scene


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
