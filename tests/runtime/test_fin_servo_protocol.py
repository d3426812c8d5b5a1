"""Both CAN fin-servo links satisfy the declared interface the loop uses
(:class:`autopilot.runtime.fin_servo.FinServo`), and the loop's table builds every profile
the scenario accepts (issue 23 item 2)."""

from __future__ import annotations

import inspect
import math
import typing

import pytest

from autopilot.flight_config import SERVO_PROTOCOLS
from autopilot.params import Params
from autopilot.runtime.dronecan_link import DronecanLink
from autopilot.runtime.fin_servo import FIN_SERVO_LINKS, FinServo, make_fin_servo
from autopilot.runtime.servo_link import ServoLink

LINKS = {"dbc": ServoLink, "dronecan": DronecanLink}


def _members() -> tuple[set[str], set[str], set[str]]:
    """The Protocol's (data attributes, properties, methods)."""
    data = set(typing.get_type_hints(FinServo))
    props = {n for n, v in vars(FinServo).items() if isinstance(v, property)}
    meths = {n for n, v in vars(FinServo).items()
             if inspect.isfunction(v) and not n.startswith("_")}
    return data, props, meths


def _instance(cls: type) -> FinServo:
    """A real link without a bus (encode only)."""
    return cls(None, lockstep=True)


@pytest.mark.parametrize("cls", [ServoLink, DronecanLink], ids=lambda c: c.__name__)
def test_link_is_a_fin_servo(cls: type) -> None:
    link = _instance(cls)
    assert isinstance(link, FinServo)
    data, props, meths = _members()
    assert data == {"conflict", "t_status"}
    assert props == {"fault", "fin_angle_rad"}
    assert {"send_command", "poll", "wait_step", "stats", "close"} <= meths
    for name in data:  # instance attributes, set by the constructor
        assert hasattr(link, name), name
    assert link.conflict is False and link.t_status is None
    for name in props:  # properties of the class, readable before any status
        assert isinstance(inspect.getattr_static(cls, name), property), name
    assert link.fault is False
    assert link.fin_angle_rad is None


@pytest.mark.parametrize("cls", [ServoLink, DronecanLink], ids=lambda c: c.__name__)
def test_method_signatures_are_compatible(cls: type) -> None:
    """Every method of the Protocol exists with the same parameters (names, kinds, defaults),
    so a call written against FinServo works on either link."""
    _, _, meths = _members()
    for name in meths:
        want = inspect.signature(getattr(FinServo, name))
        got = inspect.signature(getattr(cls, name))
        wp = [(p.name, p.kind, p.default) for p in want.parameters.values()]
        gp = [(p.name, p.kind, p.default) for p in got.parameters.values()]
        assert gp[:len(wp)] == wp, (name, got)
        # anything more the link takes has a default (the protocol's calls still bind)
        for p in list(got.parameters.values())[len(wp):]:
            assert p.default is not inspect.Parameter.empty or p.kind in (
                p.VAR_POSITIONAL, p.VAR_KEYWORD), (name, p)


@pytest.mark.parametrize("cls", [ServoLink, DronecanLink], ids=lambda c: c.__name__)
def test_protocol_calls_work_without_a_bus(cls: type) -> None:
    """What the loop calls, in its order, on a link without a bus."""
    link: FinServo = _instance(cls)
    assert link.poll(0.0) == []
    link.send_command(math.radians(3.0), 0.0, step=0, enable=True)
    link.send_command(math.nan, 0.005, step=1)  # a non-finite angle: the last one again
    assert link.wait_step(2, 0.01, 0.0) is None
    st = link.stats()
    assert isinstance(st, dict) and st["sent"] >= 1 and st["nonfinite"] == 1
    assert st["conflict"] is False
    link.close()


def test_table_has_every_scenario_profile() -> None:
    assert set(FIN_SERVO_LINKS) == set(SERVO_PROTOCOLS)
    p = Params({})
    for name, cls in LINKS.items():
        link = make_fin_servo(name, None, lockstep=False, log=None, params=p, key=None,
                              log_epoch_s=None, armed=lambda: False)
        assert type(link) is cls
        assert isinstance(link, FinServo)
        link.close()


def test_unknown_profile_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="unknown servo protocol"):
        make_fin_servo("canopen", None, lockstep=False, log=None, params=Params({}), key=None,
                       log_epoch_s=None, armed=lambda: False)
