"""The TCU application: one 0.5 ms tick of the firmware, CAN frames in, CAN frames out.

The tick is a list of stage calls in the documented order (docs/ARCHITECTURE.md, DESIGN.md
sec 5); the stages share one preallocated :class:`~firmware_py.tick_state.TickState`:

  1. receive           FrameIO.receive        decoded, supervised frames (the CanNode already
                                              ran receive supervision); invalid ones are not used
  2. estimate          Estimation.update      mu-free torque (eq 15), mu (eq 14), eq 34 alongside,
                                              optional force-sensor disturbance observer, T_d,
                                              torque balance of the off-going clutch
  3. supervise         Supervision.update     touch-point adaptation, fault monitor, phase machine
  4. references        Control.references     phase entry: ramps' start values, slip and
                                              drive-torque planners, H-inf bumpless entry
  5. shift control     Control.shift_control  H-inf in the inertia phase (sec 3.2.2)
  6. actuator control  Control.actuators      roles -> commands, PS command, inverse actuator
                                              model and force/position loops -> currents
  7. outputs           FrameIO.send           TCU_ACTUATOR_CMD, TCU_STATUS (GEAR_CMD, DIAG / 10 ms)

Every object is created in ``__init__`` and the stage methods are bound there; ``tick`` creates
no containers (tests/test_tick_allocation_trace.py, tests/test_firmware_allocation.py).
"""
from __future__ import annotations

from brdct_common.codec import Codebook
from brdct_common.rx_monitor import RxMonitor

from .calibration import FirmwareCalibration
from .control import Control
from .estimation import Estimation
from .frames import FrameIO
from .phases import PhaseLimits
from .shift_controller import HinfCoefficients
from .strategy import ShiftStrategy
from .supervision import Supervision
from .tick_state import TIEUP_OFF, TIEUP_PAPER, TickState


class TcuApplication:
    """Firmware application over one node's codebook and receive monitor."""

    def __init__(self, cal: FirmwareCalibration, strategy: ShiftStrategy, coeffs: HinfCoefficients,
                 codebook: Codebook, rx: RxMonitor, tick_s: float = 0.0005,
                 limits: PhaseLimits | None = None):
        self._init_args = (cal, strategy, coeffs, codebook, rx, tick_s, limits)
        self.cal = cal
        self.variant = cal.variant
        self.dt = tick_s
        self.state = TickState()
        self.frames = FrameIO(codebook, rx)
        self.estimation = Estimation(cal, strategy, tick_s)
        self.control = Control(cal, strategy, coeffs, self.estimation, tick_s)
        self.estimation.bind(self.control)
        self.supervision = Supervision(strategy, tick_s, limits, rx, self.estimation, self.control,
                                       cal.friction_model.mu_model)
        # the stages, bound once (the tick then builds no bound methods)
        self._receive = self.frames.receive
        self._estimate = self.estimation.update
        self._supervise = self.supervision.update
        self._references = self.control.references
        self._shift_control = self.control.shift_control
        self._actuator_control = self.control.actuators
        self._send = self.frames.send

    def tick(self, now_s: float) -> None:
        """One firmware tick at time now_s [s]; fills the tx codecs' values."""
        st = self.state
        st.t = now_s
        self._receive(st)
        self._estimate(st)
        self._supervise(st)
        self._references(st)
        self._shift_control(st)
        self._actuator_control(st)
        self._send(st)
        st.ticks += 1

    # ------------------------------------------------------------------ outside the tick
    def load_adaptation(self, path) -> dict:
        """Start-up: the persisted mu adaptation (mu_adaptation.MuAdaptation.load). A missing
        file starts from the calibration; a corrupt one too, and the returned event says why
        (the caller logs it); the firmware starts either way."""
        ad = self.control.mu_adapt
        used = ad.load(path)
        return {"event": "mu_adaptation_file", "path": str(path),
                "status": "loaded" if used else ("rejected" if ad.load_error else "absent"),
                "error": ad.load_error, "mu_factor": [ad.k1, ad.k2]}

    def save_adaptation(self, path) -> None:
        """Shut-down: persist the learned mu factors (atomic write)."""
        self.control.mu_adapt.save(path)

    def soft_reset(self) -> None:
        """UDS ECUReset softReset (firmware_py/diagnostics): every stage and the tick state
        built anew from the calibration, strategy and coefficients loaded at start-up."""
        self.__init__(*self._init_args)

    def write_diag(self) -> None:
        """Fill TCU_DIAG (every 10 ms)."""
        self.frames.write_diag(self.state, self.supervision.faults.flags)

    def tieup_description(self) -> dict | None:
        """The tie-up protocol in effect, named as result.json's analysis names it (called by the
        process for the event log, outside the tick); None outside the tie-up experiment."""
        st = self.state
        if st.tieup == TIEUP_OFF:
            return None
        paper = st.tieup == TIEUP_PAPER
        mu_free = self.estimation.pack1.has_mu_free
        if paper:
            est = "eq15" if mu_free else "torque_balance"
        else:
            est = "eq15" if mu_free else "eq34"
        ctl = self.control
        return {"protocol": "paper" if paper else "legacy",
                "mu_error_on": "oncoming" if paper or mu_free else "oncoming+offgoing",
                "mu_model_error": st.tieup_mu_error,
                "oncoming_model": ctl.act2_mu.inverse_model,
                "offgoing_model": ctl.act1.inverse_model,
                "offgoing_estimate": est,
                "offgoing_hold": "clamp" if paper else "ramp_down",
                "torque_zero_Nm": self.supervision.pm.limits.torque_zero_Nm}


__all__ = ["TcuApplication"]
