"""Online adaptation of the friction coefficient of the mu-based models (issue 11, sec 1), the way
production dry DCTs adapt their friction tables: from slip-phase observations, slowly, bounded.

What is adapted. One factor per clutch, k = mu_true / mu_model, where mu_model is what the
clutch's mu-based model assumes at the measured position before adaptation
(``ClutchActuatorController.model_mu``: the eq-34 table on the conventional pack, mu_model on
the BR-DCT, both times (1 + MuModelError)). Its users:

- the conventional pack's eq-34 inverse (torque -> normal force -> position) and its modelled
  torque (the torque balance of the off-going clutch): mu = mu_table (1 + MuModelError) k;
- the clamp of an engaged clutch on both packs (``PackModel.hold_force`` sizes it at
  ``mu_hold``): mu_hold = min(mu_design_min, k mu_model (1 + MuModelError)), i.e. a disk that
  turns out to be below the design range gets more clamp; above it the design minimum stays.
  On the BR-DCT this is the mu-based feed-forward; its torque loops stay on eq 15.

Observations (only while the clutch slips at least ``mu_adapt_min_slip_rad_s`` and carries at
least ``mu_adapt_min_torque_Nm``):

- BR-DCT: eq 14 (mu = T_eq15 / (R_c N)), measured from actuator position and force, no mu model;
- conventional: the power-source torque balance (eq 17) while the other clutch is confirmed
  open: |T_c| = |T_ps,cmd - J_ps dw_ps/dt| (the off-going torque estimator's filtered
  acceleration), mu_obs = |T_c| / (R_c N(theta)). The PMSM lag (2 ms) and the filter delay
  (~8 ms) bias single ticks; the low gain averages them over the slip phase.

Update per valid tick: dk = gain dt (mu_obs / mu_model - k), |dk| <= rate dt, k clamped to
[factor_min, factor_max]. The factor is logged every tick (firmware_signals.csv mu_factor1/2).

Persistence. ``save(path)`` writes the factors as JSON (schema ``brdct-mu-adaptation/1``, the
variant, both factors, the slip time observed); ``load(path)`` validates schema, variant and
bounds. Anything wrong (missing file excepted: a new TCU starts from the calibration) falls
back to k = 1, records why in ``load_error``, and the firmware starts anyway.

``update`` is allocation-free.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

from .calibration import FirmwareCalibration

SCHEMA = "brdct-mu-adaptation/1"


class MuAdaptation:
    """Per-clutch factor mu_true / mu_model, learned in slip phases; see the module docstring."""

    def __init__(self, cal: FirmwareCalibration, J_ps_kgm2: float, tick_s: float,
                 controllers1: tuple, controllers2: tuple, pack1, pack2):
        c = cal.closed_loop
        self.variant = cal.variant
        self.enabled = c.enabled and c.mu_adapt_enabled
        self.gain_dt = c.mu_adapt_gain_per_s * tick_s
        self.rate_dt = c.mu_adapt_rate_per_s * tick_s
        self.k_min = c.mu_adapt_factor_min
        self.k_max = c.mu_adapt_factor_max
        self.min_slip = c.mu_adapt_min_slip_rad_s
        self.min_torque = c.mu_adapt_min_torque_Nm
        self.n_min = cal.observer.N_min_N
        self.mu_design_min = cal.friction_model.mu_design_min
        self.J_ps = J_ps_kgm2
        self.dt = tick_s
        self.R_c = cal.pack.R_c
        self.mu_free = pack1.has_mu_free
        self.ctrls1 = tuple(controllers1)      # every controller of clutch 1 whose mu-based model adapts
        self.ctrls2 = tuple(controllers2)
        self.pack1 = pack1
        self.pack2 = pack2
        self.k1 = 1.0
        self.k2 = 1.0
        self.mu_obs1 = 0.0                     # last observation (0: none this tick)
        self.mu_obs2 = 0.0
        self.observed_s1 = 0.0                 # slip time observed since start-up [s]
        self.observed_s2 = 0.0
        self.active = False                    # in effect this tick (off in the tie-up experiment)
        self.load_error = ""                   # why the adaptation file was not used ("" = used or absent)
        self.loaded_from = ""

    # ------------------------------------------------------------------ per tick
    def update(self, st, a_ps: float, active: bool) -> None:
        """One tick after the estimate stage. ``a_ps``: filtered PS acceleration [rad/s^2];
        ``active``: the robust controller is in effect (False in the tie-up experiment)."""
        self.active = active and self.enabled
        self.mu_obs1 = 0.0
        self.mu_obs2 = 0.0
        if not self.active or not st.sensors_valid:
            return
        pin = st.pin
        w_ps = pin.w_ps
        s1 = w_ps - pin.w_c1
        s2 = w_ps - pin.w_c2
        c1 = self.ctrls1[0]
        c2 = self.ctrls2[0]
        if self.mu_free:
            mu1 = self._observe_eq14(s1, st.T1_mufree, st.mu1, c1)
            mu2 = self._observe_eq14(s2, st.T2_mufree, st.mu2, c2)
        else:
            t_bal = st.T_ps_cmd - self.J_ps * a_ps       # eq 17: the slipping clutch's torque
            mu1 = self._observe_balance(s1, t_bal, c1, pin.clutch2_open and not pin.clutch1_open)
            mu2 = self._observe_balance(s2, t_bal, c2, pin.clutch1_open and not pin.clutch2_open)
        if mu1 > 0.0:
            self.mu_obs1 = mu1
            self.k1 = self._step(self.k1, mu1 / c1.model_mu())
            self.observed_s1 += self.dt
            self._apply(self.ctrls1, self.pack1, self.k1)
        if mu2 > 0.0:
            self.mu_obs2 = mu2
            self.k2 = self._step(self.k2, mu2 / c2.model_mu())
            self.observed_s2 += self.dt
            self._apply(self.ctrls2, self.pack2, self.k2)

    def _observe_eq14(self, slip: float, t_eq15: float, mu_eq14: float, ctrl) -> float:
        """Eq 14 while slipping and loaded; 0 when not observable."""
        if -self.min_slip < slip < self.min_slip:
            return 0.0
        if -self.min_torque < t_eq15 < self.min_torque or ctrl.observer.N < self.n_min:
            return 0.0
        return mu_eq14 if mu_eq14 >= 0.0 else -mu_eq14

    def _observe_balance(self, slip: float, t_bal: float, ctrl, alone: bool) -> float:
        """PS torque balance (eq 17) while this clutch slips alone; 0 when not observable."""
        if not alone or -self.min_slip < slip < self.min_slip:
            return 0.0
        t = t_bal if slip > 0.0 else -t_bal          # the torque a slip in that direction carries
        n = ctrl.observer.N
        if t < self.min_torque or n < self.n_min:
            return 0.0
        return t / (self.R_c * n)

    def _step(self, k: float, k_obs: float) -> float:
        dk = self.gain_dt * (k_obs - k)
        r = self.rate_dt
        if dk > r:
            dk = r
        elif dk < -r:
            dk = -r
        k += dk
        if k > self.k_max:
            return self.k_max
        if k < self.k_min:
            return self.k_min
        return k

    def _apply(self, ctrls: tuple, pack, k: float) -> None:
        for c in ctrls:
            c.mu_factor = k
        mu = k * ctrls[0].mu_model * (1.0 + ctrls[0].mu_model_error)
        pack.mu_hold = mu if mu < self.mu_design_min else self.mu_design_min

    def reset_models(self) -> None:
        """The calibration's models exactly (factor 1, the clamp at mu_design_min): the tie-up
        experiment. The learned factors are kept (and saved); ``restore_models`` brings them back."""
        for ctrls, pack in ((self.ctrls1, self.pack1), (self.ctrls2, self.pack2)):
            for c in ctrls:
                c.mu_factor = 1.0
            pack.mu_hold = self.mu_design_min

    def restore_models(self) -> None:
        """The learned factors in every model (outside the tie-up experiment)."""
        self._apply(self.ctrls1, self.pack1, self.k1)
        self._apply(self.ctrls2, self.pack2, self.k2)

    # ------------------------------------------------------------------ persistence (outside the tick)
    def document(self) -> dict:
        return {"schema": SCHEMA, "variant": self.variant, "mu_factor": [self.k1, self.k2],
                "observed_slip_s": [self.observed_s1, self.observed_s2]}

    def save(self, path: str | Path) -> None:
        """Write the adaptation file atomically (temporary file + rename)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.document(), indent=1) + "\n")
        os.replace(tmp, path)

    def load(self, path: str | Path) -> bool:
        """Load and validate an adaptation file; on any error fall back to k = 1 and record why
        in ``load_error`` (the caller logs it). Returns True when the file was used."""
        path = Path(path)
        self.load_error = ""
        self.loaded_from = ""
        if not path.exists():
            return False
        try:
            doc = json.loads(path.read_text())
            k1, k2 = self._validate(doc, str(path))
        except (ValueError, OSError, UnicodeDecodeError) as exc:
            self.k1 = self.k2 = 1.0
            self.load_error = str(exc) if str(path) in str(exc) else f"{path}: {exc}"
            self.restore_models()
            return False
        self.k1, self.k2 = k1, k2
        self.loaded_from = str(path)
        self.restore_models()
        return True

    def load_document(self, doc, source: str) -> None:
        """Take the factors of an adaptation document (the form ``document`` returns and the file
        holds), validated as ``load`` validates a file (ValueError naming ``source``): the UDS
        soft reset carries the factors learned so far across the rebuild of the application."""
        self.k1, self.k2 = self._validate(doc, source)
        self.loaded_from = source
        self.restore_models()

    def _validate(self, doc, source: str) -> tuple[float, float]:
        if not isinstance(doc, dict):
            raise ValueError(f"{source}: top level must be a JSON object")
        if doc.get("schema") != SCHEMA:
            raise ValueError(f"{source}: field 'schema' must be {SCHEMA!r}, got {doc.get('schema')!r}")
        if doc.get("variant") != self.variant:
            raise ValueError(f"{source}: field 'variant' is {doc.get('variant')!r}, this firmware runs {self.variant!r}")
        ks = doc.get("mu_factor")
        if not isinstance(ks, list) or len(ks) != 2:
            raise ValueError(f"{source}: field 'mu_factor' must be a list of 2 numbers, got {ks!r}")
        out = []
        for i, k in enumerate(ks):
            if isinstance(k, bool) or not isinstance(k, (int, float)) or not math.isfinite(k):
                raise ValueError(f"{source}: field 'mu_factor[{i}]' must be a finite number, got {k!r}")
            if not self.k_min <= k <= self.k_max:
                raise ValueError(f"{source}: field 'mu_factor[{i}]' = {k!r} outside the calibration bounds "
                                 f"[{self.k_min}, {self.k_max}]")
            out.append(float(k))
        return out[0], out[1]


__all__ = ["MuAdaptation", "SCHEMA"]
