"""Fault schedule of a bench run (issue 6): which fault, when, for how long.

A :class:`FaultSchedule` holds :class:`FaultEvent` s. Each event is armed by a trigger -- an
absolute time, or the firmware entering a phase as the bench sees it on TCU_STATUS (``launch``:
LAUNCH/LOCKUP of the launch, ``torque``: TORQUE_PHASE, ``inertia``: INERTIA_PHASE) -- fires
``delay_s`` later and is cleared ``duration_s`` after that. The plant process calls
:meth:`FaultSchedule.update` once per tick (``PlantProcess.fault_schedule``).

Fault kinds (:data:`FAULT_KINDS`), on the plant side through the bench's own injection points:

* sensors (``BenchSensors.faults``): ``force_stuck``, ``force_drift`` [N/s], ``force_noise``
  [N sigma], ``force_saturate``, ``encoder_loss`` [counts/s], ``speed_dropout``;
* actuators (``Actuator``): ``actuator_stall``, ``actuator_slow`` (speed scale);
* pack (``pack.set_wear``, ``pack.set_spring_ageing``; the bench's one pack model serves both
  clutches, so these apply to both): ``clutch_wear``, facing wear as the touch-point shift in
  the pack's own actuation coordinate -- on the BR-DCT [rad of theta_BR], on the conventional
  pack [m of release-bearing (actuator) travel x_r] (the plate travels that / i_lev further to
  the kiss point); default the same 0.21 mm of plate travel on both (0.004 rad / 0.84 mm,
  ``pack.default_wear``); ``spring_ageing``: the return (BR-DCT) / diaphragm (conventional)
  spring's preload scaled by the value in [0, 1]. A value the pack cannot take (negative,
  not finite, beyond the travel; a scale outside 0..1) is refused with a ValueError naming the
  fault and its value: at :class:`FaultEvent` creation for the variant-independent part, by
  :meth:`FaultSchedule.check` (the plant, before the run) against the pack;
* friction (``FacingFriction.offset``, disk temperature): ``mu_step`` [absolute mu],
  ``hot_disk`` [K added to the disk temperature: fade through the mu temperature coefficient];
* bus (:class:`brdct_common.bus_faults.BusFaultInjector` on the plant's and the firmware's
  tx side, set in ``bus_plant``/``bus_firmware``): ``bus_cut`` (both directions),
  ``bus_burst``, ``bus_delay``, ``bus_duplicate``, ``bus_reorder``, ``bus_corrupt``,
  ``bus_babble`` (plant -> firmware), ``bus_off`` (the plant side, recovers at the end).

The per-tick update compares floats and ints only; work happens at the arming/firing/clearing
ticks (a handful per run).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .scenarios import (PH_FAULT, PH_INERTIA, PH_LAUNCH, PH_LOCKUP, PH_NEUTRAL, PH_TORQUE, REQ_RESET_FAULT,
                        UpshiftScenario, EXP_FAULT_CAMPAIGN)

SENSOR_KINDS = ("force_stuck", "force_drift", "force_noise", "force_saturate", "encoder_loss", "speed_dropout")
ACTUATOR_KINDS = ("actuator_stall", "actuator_slow")
PARAMETER_KINDS = ("clutch_wear", "spring_ageing", "mu_step", "hot_disk")
BUS_KINDS = ("bus_cut", "bus_burst", "bus_delay", "bus_duplicate", "bus_reorder", "bus_corrupt",
             "bus_babble", "bus_off")
FAULT_KINDS = SENSOR_KINDS + ACTUATOR_KINDS + PARAMETER_KINDS + BUS_KINDS
TRIGGERS = ("time", "launch", "torque", "inertia")

#: default magnitude per kind (unit in the module docstring)
DEFAULT_VALUE = {"force_stuck": 0.0, "force_drift": 5000.0, "force_noise": 100.0, "force_saturate": 0.0,
                 "encoder_loss": 40000.0, "speed_dropout": 0.0, "actuator_stall": 0.0,
                 "actuator_slow": 0.1, "spring_ageing": 0.7, "mu_step": -0.1,
                 "hot_disk": 450.0, "bus_delay": 2.0}
#: kinds whose default depends on the pack (unit per variant): value stays nan until
#: :meth:`FaultEvent.check` (or the firing tick) takes ``pack.default_wear``
PACK_DEFAULT_KINDS = ("clutch_wear",)
_TRIGGER_PHASES = {"launch": (PH_LAUNCH, PH_LOCKUP), "torque": (PH_TORQUE,), "inertia": (PH_INERTIA,)}


@dataclass
class FaultEvent:
    """One fault: ``kind`` on ``clutch`` (1/2) with ``value`` (nan = default), fired
    ``delay_s`` [s] after ``trigger`` (``time``: at t = delay_s), cleared after ``duration_s``."""
    kind: str
    trigger: str = "time"
    delay_s: float = 0.0
    duration_s: float = math.inf
    clutch: int = 1
    value: float = math.nan
    t_armed: float = math.nan
    t_fired: float = math.nan
    t_cleared: float = math.nan

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"FaultEvent.kind {self.kind!r} unknown; known: {', '.join(FAULT_KINDS)}")
        if self.trigger not in TRIGGERS:
            raise ValueError(f"FaultEvent.trigger {self.trigger!r} unknown; known: {', '.join(TRIGGERS)}")
        if self.clutch not in (1, 2):
            raise ValueError(f"FaultEvent.clutch must be 1 or 2, got {self.clutch}")
        if not self.delay_s >= 0.0 or not self.duration_s > 0.0:
            raise ValueError(f"FaultEvent {self.kind}: delay_s {self.delay_s} must be >= 0 and "
                             f"duration_s {self.duration_s} > 0")
        if math.isnan(self.value):
            if self.kind not in PACK_DEFAULT_KINDS:
                self.value = DEFAULT_VALUE.get(self.kind, 0.0)
        elif self.kind == "clutch_wear" and not (math.isfinite(self.value) and self.value >= 0.0):
            raise ValueError(f"FaultEvent clutch_wear: value {self.value!r} must be finite and >= 0 "
                             f"(the touch-point shift; wear only moves it later)")
        elif self.kind == "spring_ageing" and not 0.0 <= self.value <= 1.0:
            raise ValueError(f"FaultEvent spring_ageing: value {self.value!r} must be within 0..1 "
                             f"(the preload scale)")

    def check(self, pack) -> None:
        """Resolve a pack-dependent default and check the value against ``pack`` (the bench's
        pack model): ValueError naming the fault and value if the pack cannot take it."""
        if self.kind == "clutch_wear":
            if math.isnan(self.value):
                self.value = pack.default_wear
            try:
                _probe(pack, "set_wear", "touch_offset", self.value)
            except ValueError as exc:
                raise ValueError(f"FaultEvent {exc} on the {pack.variant} pack") from None
        elif self.kind == "spring_ageing":
            try:
                _probe(pack, "set_spring_ageing", "spring_preload_scale", self.value)
            except ValueError as exc:
                raise ValueError(f"FaultEvent {exc} on the {pack.variant} pack") from None


def _probe(pack, setter: str, attr: str, value: float) -> None:
    """Apply ``value`` through the pack's validating setter, then put the pack back as it was."""
    old = getattr(pack, attr)
    getattr(pack, setter)(value)
    getattr(pack, setter)(old)


@dataclass
class FaultSchedule:
    events: list = field(default_factory=list)
    bus_plant: object = None          # BusFaultInjector on the plant node's tx side
    bus_firmware: object = None       # BusFaultInjector on the firmware node's tx side
    log: list = field(default_factory=list)

    def check(self, pack) -> None:
        """Every event against the bench's pack model (:meth:`FaultEvent.check`): call before the
        run so that a value the pack cannot take is refused up front, not at its firing tick."""
        for ev in self.events:
            ev.check(pack)

    def update(self, t: float, bench, sensors, fw) -> None:
        """Once per plant tick at time t [s] with the bench, its sensors and the FirmwareView."""
        for ev in self.events:
            if ev.t_cleared == ev.t_cleared:      # not nan: done
                continue
            if ev.t_armed != ev.t_armed:
                if ev.trigger == "time" or (fw.valid and fw.phase in _TRIGGER_PHASES[ev.trigger]):
                    ev.t_armed = t
                else:
                    continue
            if ev.t_fired != ev.t_fired:
                if t >= ev.t_armed + ev.delay_s:
                    ev.t_fired = t
                    self._apply(ev, bench, sensors, True, t)
                    self.log.append((round(t, 5), "inject", ev.kind, ev.clutch, ev.value))
                continue
            if t >= ev.t_fired + ev.duration_s:
                ev.t_cleared = t
                self._apply(ev, bench, sensors, False, t)
                self.log.append((round(t, 5), "clear", ev.kind, ev.clutch, ev.value))

    def _apply(self, ev: FaultEvent, bench, sensors, on: bool, t: float) -> None:
        k = ev.clutch - 1
        f = sensors.faults
        kind = ev.kind
        act = bench.act1 if k == 0 else bench.act2
        fr = bench.friction1 if k == 0 else bench.friction2
        if kind == "force_stuck":
            f.force_stuck_value[k] = sensors.force[k]
            f.force_stuck[k] = on
        elif kind == "force_drift":
            f.force_drift_N_per_s[k] = ev.value if on else 0.0
        elif kind == "force_noise":
            f.force_noise_N[k] = ev.value if on else 0.0
        elif kind == "force_saturate":
            f.force_saturate[k] = on
        elif kind == "encoder_loss":
            f.encoder_lost_counts_per_s[k] = ev.value if on else 0.0
        elif kind == "speed_dropout":
            f.speed_dropout = on
        elif kind == "actuator_stall":
            act.stalled = on
        elif kind == "actuator_slow":
            act.speed_scale = ev.value if on else 1.0
        elif kind == "clutch_wear":
            if on:
                ev.check(bench.pack)            # resolves the pack's default (nan), refuses bad values
            bench.pack.set_wear(ev.value if on else 0.0)
        elif kind == "spring_ageing":
            bench.pack.set_spring_ageing(ev.value if on else 1.0)
        elif kind == "mu_step":
            fr.offset = ev.value if on else 0.0
        elif kind == "hot_disk":
            if on:
                if k == 0:
                    bench.temp1 += ev.value
                else:
                    bench.temp2 += ev.value
        else:
            self._bus(ev, on, t)

    def _bus(self, ev: FaultEvent, on: bool, t: float) -> None:
        mode = "bus_off" if ev.kind == "bus_off" else ev.kind[4:]
        targets = (self.bus_plant, self.bus_firmware) if mode == "cut" else (self.bus_plant,)
        for inj in targets:
            if inj is None:
                raise ValueError(f"fault {ev.kind}: no bus fault injector installed (FaultSchedule.bus_plant)")
            if on:
                if mode == "delay":
                    inj.max_delay_ticks = max(1, int(ev.value))
                inj.schedule(mode, t, t + ev.duration_s if math.isfinite(ev.duration_s) else math.inf)

    @property
    def first_injection_s(self) -> float:
        ts = [ev.t_fired for ev in self.events if ev.t_fired == ev.t_fired]
        return min(ts) if ts else math.nan

    @property
    def last_clear_s(self) -> float:
        ts = [ev.t_cleared for ev in self.events if ev.t_cleared == ev.t_cleared]
        return max(ts) if ts else math.nan


@dataclass
class FaultCampaignScenario(UpshiftScenario):
    """Launch + up-shift 1->2 with a fault schedule. Unlike the other scenarios the run does not
    end when the firmware enters FAULT_SAFE: it goes on for ``observe_s`` after the first
    injection (to see the clutches open and the torque go to zero) and, with ``recover``, asks
    for RESET_FAULT once the faults are cleared and waits for NEUTRAL (documented recovery)."""
    fault_schedule: FaultSchedule = field(default_factory=FaultSchedule)
    observe_s: float = 0.4
    recover: bool = False
    recover_wait_s: float = 0.05
    t_fault_safe: float = math.nan
    t_recovered: float = math.nan

    def finish(self, t, success, reason):
        if reason.startswith("firmware entered FAULT_SAFE"):
            if self.t_fault_safe != self.t_fault_safe:
                self.t_fault_safe = t
                self.events.append((round(t, 4), "fault safe", reason))
            return
        super().finish(t, success, reason)

    def update(self, t, bench, fw):
        super().update(t, bench, fw)
        if self.finished:
            return
        s = self.fault_schedule
        t0 = s.first_injection_s
        if t0 != t0:
            return
        if self.recover:
            tc = s.last_clear_s
            if fw.valid and fw.phase == PH_FAULT and tc == tc and t >= tc + self.recover_wait_s:
                self.requests.request = REQ_RESET_FAULT
            if self.requests.request == REQ_RESET_FAULT and fw.valid and fw.phase == PH_NEUTRAL:
                if self.t_recovered != self.t_recovered:
                    self.t_recovered = t
                    self.events.append((round(t, 4), "recovered", "NEUTRAL after RESET_FAULT"))
                self.finish(t, True, "recovered after RESET_FAULT")
            if t >= t0 + self.observe_s + 1.0:
                self.finish(t, False, "no recovery within 1 s after the observation window")
            return
        if t >= t0 + self.observe_s:
            self.finish(t, True, "observation window over")


def parse_fault_spec(spec: str) -> FaultEvent:
    """Command-line fault: ``KIND[,trigger=T][,delay=S][,duration=S][,clutch=N][,value=X]``,
    e.g. ``force_stuck,trigger=torque,delay=0.02`` (``brdct plant --fault``/``brdct bench --fault``).
    Errors name the offending part."""
    parts = [p.strip() for p in spec.split(",") if p.strip()]
    if not parts:
        raise ValueError("empty --fault specification")
    kw: dict = {}
    for part in parts[1:]:
        if "=" not in part:
            raise ValueError(f"--fault {spec!r}: {part!r} is not key=value")
        key, val = part.split("=", 1)
        try:
            if key == "trigger":
                kw["trigger"] = val
            elif key in ("delay", "duration"):
                kw[f"{key}_s"] = float(val)
            elif key == "clutch":
                kw["clutch"] = int(val)
            elif key == "value":
                kw["value"] = float(val)
            else:
                raise ValueError(f"unknown key {key!r} (trigger, delay, duration, clutch, value)")
        except ValueError as exc:
            raise ValueError(f"--fault {spec!r}: {key}={val!r}: {exc}") from None
    return FaultEvent(parts[0], **kw)


def campaign_scenario(events, observe_s: float = 0.4, recover: bool = False) -> FaultCampaignScenario:
    """A launch + up-shift with the given fault events (the ``brdct faults`` runs)."""
    return FaultCampaignScenario("fault-campaign", EXP_FAULT_CAMPAIGN, 12.0,
                                 fault_schedule=FaultSchedule(list(events)), observe_s=observe_s,
                                 recover=recover)


__all__ = ["FAULT_KINDS", "TRIGGERS", "FaultEvent", "FaultSchedule", "FaultCampaignScenario", "parse_fault_spec",
           "campaign_scenario"]
