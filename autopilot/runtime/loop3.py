"""The 3-D autopilot process's loop (issue 24): :class:`Autopilot3`, the loop of :mod:`.loop`
flying the one 3-D cycle (:func:`autopilot.cycle3.cycle3`: both planes, one supervisor, one
row) on 6-DOF navigation.

What changes from the vertical plane's loop, and only that (the ports, the clocks, the
commander, the ground station, the runners and the reports are :class:`.loop.Autopilot`'s):

* the configuration: :func:`autopilot.core3d.make_config3` of the parameters, the flight
  configuration's 3-D path (``path``) and the 6-DOF model (``vehicle6``); the C core, when
  asked, steps both planes;
* the navigation port decodes 6-DOF samples (:class:`.mavlink3d.Sample3`: the full pose, the
  body velocities over ground, the rates; every field checked, a bad one counted and dropped
  with its reason) and the rudder pair's reported angle, and answers with both commands
  (HIL_ACTUATOR_CONTROLS controls[0] elevator, controls[1] rudder);
* the vertical plane's virtual target starts at the along-track distance of the first valid
  sample (:func:`autopilot.core3d.along_track` at s = 0: what ``closed_loop3.run3`` does with
  the initial state), the horizontal one at s = 0;
* the recorder writes the 3-D row (:func:`autopilot.record3.measured_row3`, LOG3_COLUMNS) and
  the summary gains the lateral figures (:func:`autopilot.record3.lateral_summary`).

:attr:`Autopilot3.cs` is the vertical plane's :class:`autopilot.cycle.CycleState` (inside the
3-D state :attr:`Autopilot3.cs3`), so the loop's supervisor bookkeeping, the ground station's
snapshot and the summary read it as they read the 2-D loop's.

With a CAN fin servo (``--servo``) the link carries both fin pairs
(:func:`.fin_servo.make_fin_servo` with ``pairs=2``: the DBC profile's RUD_CMD / RUD_STATUS,
DroneCAN's second ArrayCommand entry): each tick polls it and gives the cycle both pairs'
reports (:func:`.fin_servo.servo_reports`: ``Cycle3Input.servo`` and ``rudder_servo``, so the
RUDDER_* triggers are on), and every cycle's commands go out as one pair
(:meth:`.fin_servo.FinServo.send_pair`: the elevator's and the rudder's of step k), as
``closed_loop3.run3`` with ``RunSpec3.servo`` exchanges them.
"""

from __future__ import annotations

from autopilot import core
from autopilot.core3d import Measurement3, along_track, make_config3
from autopilot.cycle import CycleState, ServoReport
from autopilot.cycle3 import Cycle3Config, Cycle3Input, Cycle3State, cycle3, initial_cycle3_state
from autopilot.params import Params

from .config import LinkWrapper, RuntimeConfig
from .fin_servo import servo_reports
from .loop import Autopilot
from .mavlink3d import Sample3
from .mission_modes import MissionModes

__all__ = ["Autopilot3"]

class Autopilot3(MissionModes, Autopilot):
    """The autopilot process flying the 3-D cycle (module doc). Raises ValueError without a
    3-D path, and what :class:`.loop.Autopilot` raises."""

    def __init__(self, rc: RuntimeConfig, wrap_links: LinkWrapper | None = None) -> None:
        if rc.model != "6dof" or rc.path3d is None:
            raise ValueError("the 3-D autopilot needs model = \"6dof\" and a 3-D path")
        self.cs3: Cycle3State | None = None
        self._xi_set = False  # the vertical target placed at the first sample's xi
        self.rudder = 0.0  # rad, the last rudder command
        super().__init__(rc, wrap_links)
        self.gcs_mission_version = self._mission_version()  # the start's mission is rc's
        self._init_modes()

    # the vertical plane's cycle state: what the 2-D loop's bookkeeping reads and writes
    @property
    def cs(self) -> CycleState:
        """The vertical plane's cycle state (of :attr:`cs3`)."""
        return self.cs3.vert

    @cs.setter
    def cs(self, value: CycleState) -> None:
        self.cs3 = self.cs3._replace(vert=value)

    def _configure(self, params: Params) -> None:
        from autopilot.vehicle6 import load_vehicle6, yaw_plane_vehicle

        rc = self.rc
        v6 = rc.vehicle6 if rc.vehicle6 is not None else load_vehicle6()
        self.c3 = make_config3(params, rc.path3d, v6.vertical, yaw_plane_vehicle(v6),
                               rc.disturbance)
        self.cfg = self.c3.vert
        mk = self._make_step
        flight = getattr(self, "flight", None)  # the mission's or GUIDED's (mission_modes)
        self.cc3 = Cycle3Config(self.c3, core.step if mk is None else mk(self.c3.vert),
                                core.step if mk is None else mk(self.c3.horiz), True,
                                rc.mission_end_s, getattr(flight, "altitudes", ()), mk,
                                getattr(self, "mission_hold", False))
        self.cc = self.cc3.vert
        if self.cs3 is None:
            self.cs3 = initial_cycle3_state(self.c3, 0.0, 0.0)
        if getattr(self, "nav", None) is not None:
            self.nav.set_beam_tilt(params.derived.sb_dvl_tilt_rad)

    def _apply_params(self, params: Params, reset: bool) -> None:
        """The commander's accepted change; ``reset``: new adaptive states in both planes."""
        super()._apply_params(params, reset)
        if reset:
            h = self.cs3.horiz
            self.cs3 = self.cs3._replace(horiz=core.initial_state(self.c3.horiz, s0=h.s),
                                         diag_h=None)

    def _cycle(self, inp: Cycle3Input, t: float, k: int):
        """Run the 3-D cycle and publish what it decided; the rudder command goes with every
        answer of the navigation port."""
        if self.gcs_mission_version != self._mission_version():
            self._mission_sync()
        s0 = self.cs3.horiz.s
        self.cs3, o = cycle3(self.cc3, self.cs3, inp)
        self._mission_cycle(s0, self.cs3.horiz.s, o.decision)
        self.rudder = o.rudder
        self.nav.rudder_cmd = o.rudder
        return self._publish(o, t, k)

    def _mission_version(self) -> int:
        """The held mission's version (:class:`.mission_server.MissionServer`), -1 without a
        ground-station port."""
        gcs = getattr(self, "gcs", None)
        return gcs.mission.server.version if gcs is not None else -1

    def _send_servo(self, o, t: float, k: int) -> None:
        """Both fin pairs' commands of step ``k`` at ``t`` [s] on the CAN servo link."""
        self.servo.send_pair(o.command, o.rudder, t, step=k, enable=True)

    def _servo_pair(self, t: float) -> tuple[ServoReport | None, ServoReport | None]:
        """Both pairs' servo reports at control time ``t`` [s] (the bus polled first);
        (None, None) without a CAN servo."""
        servo = self.servo
        if servo is None:
            return None, None
        servo.poll(t)
        return servo_reports(servo)

    def _sample_input(self, smp: Sample3, t: float, dt: float | None, rng) -> Cycle3Input:
        """The 3-D cycle's input of a valid sample at control time ``t`` [s]."""
        if not self._xi_set:
            self._xi_set = True
            xi0 = along_track(self.c3.path, 0.0, smp.x, smp.y)
            v = self.cs3.vert
            self.cs3 = self.cs3._replace(vert=v._replace(
                core=core.initial_state(self.c3.vert, xi0)))
        m = Measurement3(t, smp.x, smp.y, smp.z, smp.phi, smp.theta, smp.psi, smp.u, smp.v,
                         smp.w, smp.p, smp.q, smp.r)
        nav = self.nav
        srv, rsrv = self._servo_pair(t)
        return Cycle3Input(m, nav.fin_angle, nav.rudder_angle, self.armed, not self.nav_lost,
                           dt, srv, rsrv, self.gcs.targets_known(), self.gcs_t, ranges=rng)

    def _held_cycle(self, t: float, k: int):
        """The 3-D cycle without a sample at control time ``t`` [s]: the supervisor on the
        held commands (no row)."""
        srv, rsrv = self._servo_pair(t)
        return self._cycle(Cycle3Input(None, armed=self.armed, nav_ok=not self.nav_lost,
                                       servo=srv, rudder_servo=rsrv,
                                       gcs_link=self.gcs.targets_known(), gcs_t=self.gcs_t,
                                       held_cmd=self.cmd, held_rudder=self.rudder, t=t), t, k)
