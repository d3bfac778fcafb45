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
  open: T_c = T_ps,cmd - J_ps dw_ps/dt, mu_obs = |T_c| / (R_c N). The acceleration is the off-going
  torque estimator's, low-passed (first order, ~8 ms); T_ps,cmd and the clamp force N go through
  the same filter here, so that the three have the same delay: eq 17 and T_c = mu R_c N are
  linear in them, so the filtered quantities obey them too, F[T_c] = F[T_ps] - J_ps F[dw/dt] =
  mu R_c F[N] at constant mu. Mixing the unfiltered command and force with the filtered
  acceleration, as this did before, read mu 0.20-0.26 for a 0.49 facing in the start-up
  lock-up and 0.1-1.24 for a 0.5 facing in an inertia phase (conventional, mu x 1.31): the
  factors went the wrong way or nowhere. An observation is taken only once the clutch has
  slipped alone for ``_SETTLE_TAUS`` filter time constants, so that nothing from before (the
  other clutch still closing, the slip of the other sign) is left in the filters. What is left
  is the power source's own torque lag behind its command, which the firmware does not know;
  the episode's average over its ticks and the half-step update damp it.

Update per slip episode. An episode is a run of consecutive observable ticks of one clutch; it
yields one observation of the factor, the clamp-weighted ratio
k_obs = sum(mu_obs N) / sum(mu_model N) (= the torque it carried over the torque the model
gives). When the episode ends (the tick it stops being observable) and it lasted at least
``mu_adapt_episode_min_s``, dk = episode_gain (k_obs - k), |dk| <= ``mu_adapt_episode_step_max``,
k clamped to [factor_min, factor_max]; shorter episodes are dropped, and so is an episode cut
by invalid sensors or the robust controller switching off. A long slip phase is cut into
episodes of ``mu_adapt_episode_max_s``, so that its own models improve while it lasts (the
power-on down-shift's off-going clutch slips for ~0.5 s; with its factor fixed for the whole
phase a facing 1.7x above its model kept the PS from reaching synchronism: inertia-phase
time-out, 25 cells of the fine conventional down-shift grid). A short slip teaches as much as
a long one: a conventional start-up lock-up or up-shift inertia phase gives ~2-25 ms of settled
observation, which a per-tick law with a 0.25 s time constant (the first form of this) turned
into a 0.2 % change per shift. The factor is logged every tick (firmware_signals.csv
mu_factor1/2), the episodes are counted.

Persistence. ``save(path)`` writes the factors as JSON (schema ``brdct-mu-adaptation/1``, the
variant, both factors, the slip time observed in total across restarts); ``load(path)`` validates schema, variant and
bounds. Anything wrong (missing file excepted: a new TCU starts from the calibration) falls
back to k = 1, records why in ``load_error``, and the firmware starts anyway.

Below the design range. The episode's observed mu itself, sum(mu_obs N) / sum(N), is an absolute
measurement (no model in it). A slip phase (consecutive episodes of one clutch) is judged by its
first episode. When the latest slip phase of *both* clutches observed mu below
``mu_low_fault_fraction`` x mu_design_min, ``mu_low1/2`` (the clutch judged last) is set and the
fault monitor latches FAULT_MU_LOW1/2: the safe state, with the reason named, instead of
shifting a pack whose facings are both outside the range the calibration was designed for (the
envelope's mu x 0.1-0.25 cells: both facings at the plant's floor, mu 0.15, half the design
minimum). One facing alone is not enough: a disk that fades in one engagement (the fault
campaign's hot disk, mu ~0.15 at +450 K on one clutch) is carried with more clamp (issue 11
sec 4: adapt before giving up). Before, facings at the floor ended in a lock-up time-out when the
clamp ran out (BR-DCT), or completed (conventional down-shift; and the BR-DCT too once the
adaptation learned). A slip phase judged in range clears the condition; RESET_FAULT clears it
too (``rearm_low``: in FAULT_SAFE nothing slips, so without it the reset would be refused until
a restart), and the facings are judged afresh in the next slip phases.

Shared prior (``mu_adapt_shared_prior``, off in the shipped calibrations). Until a clutch has
slipped under observation itself (``own1/2``), its models take the other clutch's factor at each
of that clutch's episodes. It helps when both facings are alike and hurts when they differ
(docs/experiments.md, "A shared prior, measured on facings that differ").

``update`` is allocation-free.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

from .calibration import FirmwareCalibration

if TYPE_CHECKING:    # annotations only: typed, the compiled build reads their fields natively
    from .actuator_control import ClutchActuatorController
    from .pack_model import PackModel
    from .tick_state import TickState

SCHEMA = "brdct-mu-adaptation/1"

# conventional balance observation: slip alone this many filter time constants first (3: 5 % of
# what was in the filters is left)
_SETTLE_TAUS = 3.0


class MuAdaptation:
    """Per-clutch factor mu_true / mu_model, learned in slip phases; see the module docstring."""

    def __init__(self, cal: FirmwareCalibration, J_ps_kgm2: float, tick_s: float,
                 controllers1: tuple[ClutchActuatorController, ...],
                 controllers2: tuple[ClutchActuatorController, ...], pack1: PackModel, pack2: PackModel,
                 accel_filter_w_rad_s: float):
        c = cal.closed_loop
        self.variant = cal.variant
        self.enabled = c.enabled and c.mu_adapt_enabled
        self.shared_prior = c.mu_adapt_shared_prior
        self.episode_gain = c.mu_adapt_episode_gain
        self.episode_step = c.mu_adapt_episode_step_max
        self.episode_min_ticks = max(1, int(math.ceil(c.mu_adapt_episode_min_s / tick_s - 1e-9)))
        # below the design range: the episode's observed mu itself (absolute, independent of any
        # model error) under this in the latest slip phase of both clutches (module docstring)
        self.mu_low_limit = c.mu_low_fault_fraction * cal.friction_model.mu_design_min
        self.last_low1 = False                 # the latest judged slip phase of each clutch was low
        self.last_low2 = False
        self._phase_judged1 = False            # this slip phase of clutch 1 was counted already
        self._phase_judged2 = False
        self.mu_low1 = False                   # FAULT_MU_LOW condition of each clutch
        self.mu_low2 = False
        self.episode_max_ticks = max(self.episode_min_ticks,
                                     int(math.ceil(c.mu_adapt_episode_max_s / tick_s - 1e-9)))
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
        # the filter of the PS acceleration (offgoing_torque_estimator), applied here to the PS
        # torque command and the clamp forces (conventional balance observation)
        k = accel_filter_w_rad_s * tick_s
        self.filter_k = k if k < 1.0 else 1.0
        self.settle_ticks = int(math.ceil(_SETTLE_TAUS / (accel_filter_w_rad_s * tick_s)))
        self.T_ps_f = 0.0                      # filtered PS torque command [Nm]
        self.N1_f = 0.0                        # filtered clamp forces [N]
        self.N2_f = 0.0
        self.alone1 = 0                        # ticks clutch 1 has slipped alone
        self.alone2 = 0
        self._primed = False
        self.k1 = 1.0
        self.k2 = 1.0
        self.mu_obs1 = 0.0                     # last observation (0: none this tick)
        self.mu_obs2 = 0.0
        self.observed_s1 = 0.0                 # slip time observed since start-up [s]
        self.observed_s2 = 0.0
        self.episodes1 = 0                     # episodes that updated the factor since start-up
        self.episodes2 = 0
        self.own1 = False                      # the factor is this clutch's own (an episode of it, or a
        self.own2 = False                      # file that had observed it), not the other's as prior
        self.k_obs1 = 0.0                      # the last such episode's observation (0: none yet)
        self.k_obs2 = 0.0
        self._sum_obs1 = 0.0                   # the open episode: sum(mu_obs N), sum(mu_model N), sum(N), ticks
        self._sum_mdl1 = 0.0
        self._sum_w1 = 0.0
        self._n1 = 0
        self._sum_obs2 = 0.0
        self._sum_mdl2 = 0.0
        self._sum_w2 = 0.0
        self._n2 = 0
        self.active = False                    # in effect this tick (off in the tie-up experiment)
        self.load_error = ""                   # why the adaptation file was not used ("" = used or absent)
        self.loaded_from = ""

    # ------------------------------------------------------------------ per tick
    def update(self, st: TickState, a_ps: float, active: bool) -> None:
        """One tick after the estimate stage. ``a_ps``: filtered PS acceleration [rad/s^2];
        ``active``: the robust controller is in effect (False in the tie-up experiment)."""
        self.active = active and self.enabled
        self.mu_obs1 = 0.0
        self.mu_obs2 = 0.0
        if not self.active or not st.sensors_valid:
            self._primed = False
            self.alone1 = 0
            self.alone2 = 0
            self._n1 = 0                        # an episode cut here is dropped, not learned
            self._n2 = 0
            return
        pin = st.pin
        w_ps = pin.w_ps
        s1 = w_ps - pin.w_c1
        s2 = w_ps - pin.w_c2
        c1 = self.ctrls1[0]
        c2 = self.ctrls2[0]
        n1 = c1.observer.N
        n2 = c2.observer.N
        if self.mu_free:
            mu1 = self._observe_eq14(s1, st.T1_mufree, st.mu1, c1)
            mu2 = self._observe_eq14(s2, st.T2_mufree, st.mu2, c2)
            w1 = n1
            w2 = n2
        else:
            if self._primed:
                k = self.filter_k
                self.T_ps_f += (st.T_ps_cmd - self.T_ps_f) * k
                self.N1_f += (n1 - self.N1_f) * k
                self.N2_f += (n2 - self.N2_f) * k
            else:
                self.T_ps_f = st.T_ps_cmd
                self.N1_f = n1
                self.N2_f = n2
                self._primed = True
            t_bal = self.T_ps_f - self.J_ps * a_ps      # eq 17, filtered: the slipping clutch's torque
            ms = self.min_slip
            if pin.clutch2_open and not pin.clutch1_open and (s1 >= ms or s1 <= -ms):
                self.alone1 += 1
            else:
                self.alone1 = 0
            if pin.clutch1_open and not pin.clutch2_open and (s2 >= ms or s2 <= -ms):
                self.alone2 += 1
            else:
                self.alone2 = 0
            w1 = self.N1_f
            w2 = self.N2_f
            mu1 = self._observe_balance(s1, t_bal, w1, self.alone1 >= self.settle_ticks)
            mu2 = self._observe_balance(s2, t_bal, w2, self.alone2 >= self.settle_ticks)
        if mu1 > 0.0:
            self.mu_obs1 = mu1
            self._sum_obs1 += mu1 * w1
            self._sum_mdl1 += c1.model_mu() * w1
            self._sum_w1 += w1
            self._n1 += 1
            self.observed_s1 += self.dt
            if self._n1 >= self.episode_max_ticks:
                self._close1()
        elif self._n1:
            self._close1()
            self._phase_judged1 = False         # the slip phase ended
        if mu2 > 0.0:
            self.mu_obs2 = mu2
            self._sum_obs2 += mu2 * w2
            self._sum_mdl2 += c2.model_mu() * w2
            self._sum_w2 += w2
            self._n2 += 1
            self.observed_s2 += self.dt
            if self._n2 >= self.episode_max_ticks:
                self._close2()
        elif self._n2:
            self._close2()
            self._phase_judged2 = False         # the slip phase ended

    def _close1(self) -> None:
        """End of a clutch-1 episode: its observation updates k1 if it lasted long enough."""
        if self._n1 >= self.episode_min_ticks and self._sum_mdl1 > 0.0:
            k_obs = self._sum_obs1 / self._sum_mdl1
            self.k_obs1 = k_obs
            self.k1 = self._step(self.k1, k_obs)
            self.episodes1 += 1
            self.own1 = True
            self._apply(self.ctrls1, self.pack1, self.k1)
            if self.shared_prior and not self.own2:
                self.k2 = self.k1
                self._apply(self.ctrls2, self.pack2, self.k2)
            if not self._phase_judged1:       # a slip phase is judged by its first episode
                self._phase_judged1 = True
                self.last_low1 = self._sum_obs1 < self.mu_low_limit * self._sum_w1
                self._judge(1)
        self._sum_obs1 = 0.0
        self._sum_mdl1 = 0.0
        self._sum_w1 = 0.0
        self._n1 = 0

    def _close2(self) -> None:
        if self._n2 >= self.episode_min_ticks and self._sum_mdl2 > 0.0:
            k_obs = self._sum_obs2 / self._sum_mdl2
            self.k_obs2 = k_obs
            self.k2 = self._step(self.k2, k_obs)
            self.episodes2 += 1
            self.own2 = True
            self._apply(self.ctrls2, self.pack2, self.k2)
            if self.shared_prior and not self.own1:
                self.k1 = self.k2
                self._apply(self.ctrls1, self.pack1, self.k1)
            if not self._phase_judged2:       # a slip phase is judged by its first episode
                self._phase_judged2 = True
                self.last_low2 = self._sum_obs2 < self.mu_low_limit * self._sum_w2
                self._judge(2)
        self._sum_obs2 = 0.0
        self._sum_mdl2 = 0.0
        self._sum_w2 = 0.0
        self._n2 = 0

    def _judge(self, clutch: int) -> None:
        """A slip phase of ``clutch`` was just judged: FAULT_MU_LOW of that clutch when the latest
        slip phases of both were low; a phase in range clears both conditions (the latched code
        itself stays until RESET_FAULT, fault_monitor.py)."""
        if self.last_low1 and self.last_low2:
            if clutch == 1:
                self.mu_low1 = True
            else:
                self.mu_low2 = True
        else:
            self.mu_low1 = False
            self.mu_low2 = False

    def rearm_low(self) -> None:
        """RESET_FAULT: forget the below-the-design-range judgement, so that the reset is
        accepted (FAULT_SAFE has no slip phase that could clear it) and the facings are judged
        afresh in the next slip phases of both clutches (a faded disk may have recovered). The
        learned factors are kept."""
        self.mu_low1 = False
        self.mu_low2 = False
        self.last_low1 = False
        self.last_low2 = False

    def _observe_eq14(self, slip: float, t_eq15: float, mu_eq14: float, ctrl: ClutchActuatorController) -> float:
        """Eq 14 while slipping and loaded; 0 when not observable."""
        if -self.min_slip < slip < self.min_slip:
            return 0.0
        if -self.min_torque < t_eq15 < self.min_torque or ctrl.observer.N < self.n_min:
            return 0.0
        return mu_eq14 if mu_eq14 >= 0.0 else -mu_eq14

    def _observe_balance(self, slip: float, t_bal: float, n: float, settled: bool) -> float:
        """Filtered PS torque balance (eq 17) over the filtered clamp force ``n`` [N] once this
        clutch has slipped alone long enough (``settled``); 0 when not observable."""
        if not settled:
            return 0.0
        t = t_bal if slip > 0.0 else -t_bal          # the torque a slip in that direction carries
        if t < self.min_torque or n < self.n_min:
            return 0.0
        return t / (self.R_c * n)

    def _step(self, k: float, k_obs: float) -> float:
        """One episode's update of a factor k toward its observation k_obs (module docstring)."""
        dk = self.episode_gain * (k_obs - k)
        r = self.episode_step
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

    def _apply(self, ctrls: tuple[ClutchActuatorController, ...], pack: PackModel, k: float) -> None:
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
        """What the adaptation file holds (``observed_slip_s``: slip time observed in total, this
        start-up and those before it)."""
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
            self.own1 = self.own2 = False
            self.load_error = str(exc) if str(path) in str(exc) else f"{path}: {exc}"
            self.restore_models()
            return False
        self.k1, self.k2 = k1, k2
        self._take_history(doc)
        self.loaded_from = str(path)
        self.restore_models()
        return True

    def load_document(self, doc, source: str) -> None:
        """Take the factors of an adaptation document (the form ``document`` returns and the file
        holds), validated as ``load`` validates a file (ValueError naming ``source``): the UDS
        soft reset carries the factors learned so far across the rebuild of the application."""
        self.k1, self.k2 = self._validate(doc, source)
        self._take_history(doc)
        self.loaded_from = source
        self.restore_models()

    def _take_history(self, doc: dict) -> None:
        """From a (validated) document: the slip time observed so far (``observed_slip_s``, kept
        adding up across restarts) and which factors are the clutch's own, not to be replaced by
        the shared prior: the clutch slipped under observation (> 0), or its factor is not the
        calibration's 1 (a file written before the totals were kept, or by hand)."""
        obs = doc.get("observed_slip_s")
        ks = doc["mu_factor"]
        self.own1 = ks[0] != 1.0
        self.own2 = ks[1] != 1.0
        if isinstance(obs, list) and len(obs) == 2 and all(
                isinstance(o, (int, float)) and not isinstance(o, bool) and math.isfinite(o) and o >= 0.0
                for o in obs):
            self.observed_s1 = float(obs[0])
            self.observed_s2 = float(obs[1])
            self.own1 = self.own1 or obs[0] > 0.0
            self.own2 = self.own2 or obs[1] > 0.0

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
