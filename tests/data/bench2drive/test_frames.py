import numpy as np
import pytest

from vlga.data.bench2drive.frames import CARLA_TO_VLGA, rotate_angular_velocity


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


@pytest.mark.parametrize("kind", ["rotation", "carla_to_vlga", "reflected_rotation"])
def test_rotated_angular_velocity_gives_the_same_point_velocities(kind):
    """A rigid body's point velocities v = ω × r, mapped into the target frame, equal ω' × r' there."""
    rng = np.random.default_rng(0)
    m = {"rotation": _rotation(rng), "carla_to_vlga": CARLA_TO_VLGA[:3, :3],
         "reflected_rotation": CARLA_TO_VLGA[:3, :3] @ _rotation(rng)}[kind]
    omega, points = rng.normal(size=3), rng.normal(size=(5, 3))
    target = rotate_angular_velocity(m, omega)
    np.testing.assert_allclose(np.cross(target, points @ m.T), np.cross(omega, points) @ m.T, atol=1e-12)
