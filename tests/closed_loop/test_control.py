"""The agent's control object: the real ``carla.VehicleControl`` where the client is installed, else the
look-alike with the same fields and defaults."""

import importlib.metadata

import pytest
from packaging.requirements import Requirement

from vlga.closed_loop.control import VehicleControl, make_control

FIELDS = ("throttle", "steer", "brake", "hand_brake", "reverse", "manual_gear_shift", "gear")


def _carla_requirement() -> Requirement:
    found = [Requirement(r) for r in importlib.metadata.requires("vlga") or [] if r.startswith("carla")]
    assert len(found) == 1, f"expected one carla requirement in vlga's metadata, got {found}"
    return found[0]


def test_control_is_the_real_carla_class_wherever_the_test_extra_installs_the_client():
    requirement = _carla_requirement()
    if not requirement.marker.evaluate({"extra": "test"}):
        # No client wheel for this platform: the agent must fall back to the look-alike.
        with pytest.raises(ImportError):
            import carla  # noqa: F401
        assert type(make_control(0.0, 0.0, 0.0)) is VehicleControl
        return
    import carla

    assert importlib.metadata.version("carla") in requirement.specifier
    control = make_control(steer=-0.25, throttle=0.5, brake=0.0)
    assert type(control) is carla.VehicleControl
    assert (control.steer, control.throttle, control.brake) == (-0.25, 0.5, 0.0)
    # The look-alike mirrors the real class: same fields, same defaults.
    default, real_default = VehicleControl(), carla.VehicleControl()
    assert [getattr(default, f) for f in FIELDS] == [getattr(real_default, f) for f in FIELDS]


def test_without_the_client_the_look_alike_is_returned(without_carla):
    control = make_control(steer=0.1, throttle=0.2, brake=1.0)
    assert type(control) is VehicleControl and (control.steer, control.throttle, control.brake) == (0.1, 0.2, 1.0)
