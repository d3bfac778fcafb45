"""The powertrain test bench of the paper (sec 3.1, Figs 9-11) as one fixed-step model.

State and physics:
- PMSM power source with flywheel inertia J_ps, torque limit, first-order torque response,
  torque mode or its own speed controller (the launch experiments hold 370 / -400 rpm).
- Two clutch packs (clutch 1 on the odd shaft, clutch 2 on the even shaft), each with an
  electric actuator: DC motor with a first-order current loop, ball screw, Coulomb + viscous
  friction, travel end stops and a speed limit. The pack (``clutch_pack``) turns the actuator
  travel into the normal force and the clutch torque into the actuator's load.
- Drivetrain from the free bodies of Fig 11 (derived from first principles, see
  docs/plant_model.md): on the bench each clutch shaft is fixed to its gear (sec 3.1), so both
  clutch shafts turn with the drive-shaft input, w_c1 = i1 w_d, w_c2 = i2 w_d:
      J_ps dw_ps/dt  = T_ps - T_c1 - T_c2
      J_out dw_d/dt  = i1 T_c1 + i2 T_c2 - T_d,   J_out = i1^2 J_c1 + i2^2 J_c2 + J_d   (eq 26)
      J_v dw_v/dt    = T_d - T_v                                                     (eq 21)
      T_d = k_d (theta_d - theta_v) + c_d (w_d - w_v)                                (eq 22)
  With T_c1 = 0 this is exactly the reduced model of eqs 23-27.
- Stick-slip per clutch (Karnopp): a clutch whose slip is inside the stick window and whose
  required torque is within mu_s R_c N is locked and carries exactly what the dynamics need;
  otherwise it slips with mu(slip, T) R_c N sign(slip). Both clutches locked at once (possible
  only at standstill of the input) is statically determinate and solved as such. Tie-up is
  therefore whatever the physics gives; nothing is scripted.
- Brake/road load on the vehicle inertia, also stick-slip.
- Per clutch a two-node thermal model (``thermal``: facing surface layer and plate body) heated
  by the friction power |T_c slip|; the facing mu (``friction``) reads the SURFACE temperature,
  the sliding speed |slip| R_c and the contact pressure N / A_face. ``temp1``/``temp2`` are the
  surface temperatures (what mu sees, sent as BENCH_STATUS C1/C2_DiskTemp); the bulk plate
  temperatures are ``thermal1.T_b``/``thermal2.T_b``.
- Optional seeded spread (``params.variation``, plant_sim.variation): facing mu level per
  clutch and the pack tolerances, applied here at construction; the firmware never sees it.

Integration: semi-implicit (symplectic) Euler with ``substeps`` internal steps per 0.5 ms tick.
All per-tick state is plain floats on this object; ``step()`` creates no containers.
"""
from __future__ import annotations

import math
import random
from typing import Any

from brdct_common.generated.dbc_values import ActuatorDriverMode, PsMode

from .clutch_pack import make_pack
from .friction import FacingFriction
from .params import BenchParams
from .power_source import EngineLikeSource
from .thermal import ClutchThermal

TWO_PI = 2.0 * math.pi
G_ACC = 9.81

# Actuator command modes (DBC TCU_ACTUATOR_CMD.Cx_Mode) and power source modes (PS_Mode), as
# plain ints (cheap compares in the tick) from the generated value tables
ACT_RETRACT, ACT_CURRENT, ACT_HOLD = (int(ActuatorDriverMode.RETRACT), int(ActuatorDriverMode.CURRENT),
                                      int(ActuatorDriverMode.HOLD))
PS_OFF, PS_TORQUE, PS_SPEED = int(PsMode.OFF), int(PsMode.TORQUE), int(PsMode.SPEED)

FLAG_SELF_LOCK_C1 = 1
FLAG_SELF_LOCK_C2 = 2
FLAG_RETRACTED = 4
FLAG_FORCE_SAT = 8
FLAG_TORQUE_SAT = 16


class Actuator:
    """Electric clutch actuator state: DC motor + ball screw, lumped at the screw output."""

    __slots__ = ("x", "v", "current", "current_cmd", "mode", "force_motor", "load", "stalled",
                 "speed_scale")

    def __init__(self):
        self.x = 0.0             # release travel [m], 0 = retracted end stop
        self.v = 0.0             # [m/s]
        self.current = 0.0       # [A] motor current (after the driver's current loop)
        self.current_cmd = 0.0   # [A]
        self.mode = ACT_RETRACT
        self.force_motor = 0.0   # [N] screw force from the motor
        self.load = 0.0          # [N] F_r, the pack's reaction at the actuator output
        self.stalled = False     # fault injection: actuator seized
        self.speed_scale = 1.0   # fault injection: slow actuator (<1)


class Bench:
    """One bench variant (BR-DCT or conventional), advanced by ``step()`` every 0.5 ms."""

    def __init__(self, params: BenchParams):
        self.params = params
        var: Any = params.variation               # seeded spread; its tolerances are already in params.pack
        self.pack = make_pack(params)
        self.variant = params.variant
        p = params
        dt = p.drivetrain
        self.tick_s = p.integration.tick_s
        self.substeps = p.integration.substeps
        self.h = self.tick_s / self.substeps
        self.i1 = dt.i1
        self.i2 = dt.i2
        self.J_ps = dt.J_ps
        self.J_out = dt.J_out
        self.J_v = dt.J_v
        self.k_d = dt.k_d
        self.c_d = dt.c_d
        self.R_c = self.pack.R_c
        self.friction1 = FacingFriction(p.friction, self.R_c,
                                        var.mu_level(1) if var is not None else 1.0)
        self.friction2 = FacingFriction(p.friction, self.R_c,
                                        var.mu_level(2) if var is not None else 1.0)
        self.thermal1 = ClutchThermal(p.thermal, p.friction)
        self.thermal2 = ClutchThermal(p.thermal, p.friction)
        self.stick_speed = p.friction.stick_speed
        a = p.actuator
        self.screw_gain = a.torque_constant * TWO_PI / a.screw_lead * a.screw_efficiency  # N/A
        self.m_eq = a.motor_inertia * (TWO_PI / a.screw_lead) ** 2                      # kg
        self.roll_torque = p.road_load.rolling_coeff * dt.vehicle_mass * G_ACC * dt.wheel_radius
        self.rng = random.Random(p.sensors.seed)
        self.act1 = Actuator()
        self.act2 = Actuator()
        self.engine: EngineLikeSource | None = None   # the drive-away scenarios' engine-like source
        self.T_grade = 0.0            # road-grade torque at the wheel [Nm] (> 0 pulls backwards)
        self.reset()

    # ------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Bench at rest: clutches open, vehicle stopped, disks at ambient temperature."""
        self.t = 0.0
        self.tick = 0
        for act in (self.act1, self.act2):
            act.x = 0.0
            act.v = 0.0
            act.current = 0.0
            act.current_cmd = 0.0
            act.mode = ACT_RETRACT
            act.stalled = False
            act.speed_scale = 1.0
        self.w_ps = 0.0
        self.w_d = 0.0
        self.w_v = 0.0
        self.twist = 0.0              # theta_d - theta_v [rad]
        self.T_ps = 0.0               # actual PMSM torque [Nm]
        self.ps_mode = PS_OFF
        self.ps_torque_cmd = 0.0
        self.ps_speed_cmd = 0.0
        self.ps_integral = 0.0
        self.brake_cmd = 0.0          # brake torque request of the load module [Nm]
        self.T_c1 = 0.0
        self.T_c2 = 0.0
        self.N1 = 0.0
        self.N2 = 0.0
        amb = self.params.thermal.ambient
        self.thermal1.reset(amb)
        self.thermal2.reset(amb)
        self.mu1 = self.friction1.kinetic(0.0, amb)
        self.mu2 = self.friction2.kinetic(0.0, amb)
        self.stuck1 = False
        self.stuck2 = False
        self.vehicle_stuck = True
        self.T_d = 0.0
        self.T_v = 0.0
        self.temp1 = amb              # facing SURFACE temperatures [degC] (thermal1/2.T_s)
        self.temp2 = amb
        self.flags = 0
        self.self_lock_events = 0
        self.energy_dissipated = 0.0  # J, clutch slip + damping + brake + actuator (diagnostic)
        self.work_in = 0.0            # J, power source work

    def set_disk_temperature(self, clutch: int, temp_c: float) -> None:
        """Warm start: surface and body of clutch 1 or 2 at ``temp_c`` [degC] (a scenario that
        states its disk temperature). Also resets that clutch's heat ledger."""
        if clutch not in (1, 2):
            raise ValueError(f"clutch must be 1 or 2, got {clutch!r}")
        if not -40.0 <= temp_c <= 600.0:
            raise ValueError(f"disk temperature {temp_c} degC outside -40..600 degC")
        th = self.thermal1 if clutch == 1 else self.thermal2
        th.reset(float(temp_c))
        if clutch == 1:
            self.temp1 = th.T_s
        else:
            self.temp2 = th.T_s

    # ------------------------------------------------------------------------------------
    def set_actuator(self, clutch: int, mode: int, current_a: float) -> None:
        act = self.act1 if clutch == 1 else self.act2
        act.mode = mode
        if mode == ACT_CURRENT:
            act.current_cmd = current_a
        elif mode == ACT_RETRACT:
            act.current_cmd = self.params.command.retract_current
        # ACT_HOLD keeps the last current command

    def set_power_source(self, mode: int, torque_nm: float, speed_rad_s: float) -> None:
        if mode != self.ps_mode and mode == PS_SPEED:
            self.ps_integral = self.T_ps   # bumpless: the drive's speed loop starts at the present torque
        self.ps_mode = mode
        self.ps_torque_cmd = torque_nm
        self.ps_speed_cmd = speed_rad_s

    def retract_all(self) -> None:
        """Command timeout reaction: both actuators retract (clutches open), PMSM torque off."""
        self.set_actuator(1, ACT_RETRACT, 0.0)
        self.set_actuator(2, ACT_RETRACT, 0.0)
        self.set_power_source(PS_OFF, 0.0, 0.0)
        self.flags |= FLAG_RETRACTED

    # ------------------------------------------------------------------------------------
    def _actuator_substep(self, act: Actuator, normal_force: float, torque: float, h: float) -> None:
        """Motor current loop, screw force, load and friction; semi-implicit Euler, end stops.
        ``normal_force``: N at act.x, computed at the start of this substep."""
        pa = self.params.actuator
        current = act.current
        current += (act.current_cmd - current) * (h / pa.current_loop_tau)
        lim = pa.current_limit
        if current > lim:
            current = lim
        elif current < -lim:
            current = -lim
        act.current = current
        f_m = self.screw_gain * current
        act.force_motor = f_m
        x = act.x
        load = self.pack.load_force(x, normal_force, torque)
        act.load = load
        if act.stalled:
            act.v = 0.0
            return
        net = f_m - load
        v = act.v
        fc = pa.coulomb_friction
        if v == 0.0 and -fc <= net <= fc:
            return                                     # static friction holds
        if v > 0.0 or (v == 0.0 and net > 0.0):
            net -= fc + pa.viscous_friction * v
        else:
            net += fc - pa.viscous_friction * v
        v_new = v + h * net / self.m_eq
        if (v > 0.0 and v_new < 0.0) or (v < 0.0 and v_new > 0.0):
            v_new = 0.0                                # friction cannot reverse the motion
        vmax = pa.speed_limit * act.speed_scale
        if v_new > vmax:
            v_new = vmax
        elif v_new < -vmax:
            v_new = -vmax
        x = x + h * v_new
        if x <= pa.travel_min:
            x = pa.travel_min
            if v_new < 0.0:
                v_new = 0.0
        elif x >= pa.travel_max:
            x = pa.travel_max
            if v_new > 0.0:
                v_new = 0.0
        act.x = x
        act.v = v_new
        self.energy_dissipated += h * abs(v_new) * fc

    def _drivetrain_substep(self, h: float) -> None:
        """Stick-slip solve of both clutches (T_c1, T_c2, stuck flags), then the drivetrain's
        semi-implicit Euler step (module docstring) and the vehicle's stick-slip.

        One function for both (they run twice per tick): the solve's results stay in locals
        instead of a round trip through the attributes and a call per substep."""
        T_ps = self.T_ps
        T_d = self.k_d * self.twist + self.c_d * (self.w_d - self.w_v)
        self.T_d = T_d
        i1 = self.i1
        i2 = self.i2
        J_ps = self.J_ps
        J_out = self.J_out
        w_ps0 = self.w_ps
        w_d0 = self.w_d
        N1 = self.N1
        N2 = self.N2
        # --- stick-slip solve (Karnopp, module docstring)
        s1 = w_ps0 - i1 * w_d0
        s2 = w_ps0 - i2 * w_d0
        eps = self.stick_speed
        R_c = self.R_c
        # static mu at temp and N of this substep (Bench.step's kinetic_static)
        cap1 = self.friction1.last_static * R_c * N1
        cap2 = self.friction2.last_static * R_c * N2
        kin1 = self.mu1 * R_c * N1
        kin2 = self.mu2 * R_c * N2
        c1 = -eps < s1 < eps and cap1 > 0.0
        c2 = -eps < s2 < eps and cap2 > 0.0
        stuck1 = False
        stuck2 = False
        # slipping torques with the sign of the slip (used unless the clutch sticks)
        T1 = kin1 if s1 > 0.0 else -kin1
        T2 = kin2 if s2 > 0.0 else -kin2
        if c1 and c2:
            # both locked: input and output rigid, T_c1 and T_c2 statically determinate
            n1 = (T_d - i2 * T_ps) / (i1 - i2)
            n2 = T_ps - n1
            ok1 = -cap1 <= n1 <= cap1
            ok2 = -cap2 <= n2 <= cap2
            if ok1 and ok2:
                stuck1 = stuck2 = True
                T1 = n1
                T2 = n2
            elif (abs(n1) / cap1) >= (abs(n2) / cap2):
                c1 = False
                T1 = kin1 if n1 > 0.0 else -kin1
            else:
                c2 = False
                T2 = kin2 if n2 > 0.0 else -kin2
        if not (stuck1 and stuck2):
            if c1:
                a_d = (i1 * T_ps + (i2 - i1) * T2 - T_d) / (J_out + i1 * i1 * J_ps)
                need = T_ps - T2 - J_ps * i1 * a_d
                if -cap1 <= need <= cap1:
                    stuck1 = True
                    T1 = need
                else:
                    T1 = kin1 if need > 0.0 else -kin1
            elif c2:
                a_d = (i2 * T_ps + (i1 - i2) * T1 - T_d) / (J_out + i2 * i2 * J_ps)
                need = T_ps - T1 - J_ps * i2 * a_d
                if -cap2 <= need <= cap2:
                    stuck2 = True
                    T2 = need
                else:
                    T2 = kin2 if need > 0.0 else -kin2
        self.T_c1 = T1
        self.T_c2 = T2
        self.stuck1 = stuck1
        self.stuck2 = stuck2
        # --- drivetrain (eqs 21, 22, 26)
        if stuck1 and stuck2:
            a_ps = 0.0
            a_d = 0.0
        else:
            a_ps = (T_ps - T1 - T2) / J_ps
            a_d = (i1 * T1 + i2 * T2 - T_d) / J_out
        w_ps = w_ps0 + h * a_ps
        w_d = w_d0 + h * a_d
        if stuck1:
            w_d = (J_out * w_d + i1 * J_ps * w_ps) / (J_out + i1 * i1 * J_ps)
            w_ps = i1 * w_d
        elif stuck2:
            w_d = (J_out * w_d + i2 * J_ps * w_ps) / (J_out + i2 * i2 * J_ps)
            w_ps = i2 * w_d
        else:
            # a slipping clutch whose slip changes sign within the step sticks at zero slip
            # (momentum-conserving projection); the next step's stick test decides
            s1_1 = w_ps - i1 * w_d
            s2_1 = w_ps - i2 * w_d
            if N1 > 0.0 and s1 * s1_1 < 0.0:
                w_d = (J_out * w_d + i1 * J_ps * w_ps) / (J_out + i1 * i1 * J_ps)
                w_ps = i1 * w_d
            elif N2 > 0.0 and s2 * s2_1 < 0.0:
                w_d = (J_out * w_d + i2 * J_ps * w_ps) / (J_out + i2 * i2 * J_ps)
                w_ps = i2 * w_d
        self.w_ps = w_ps
        self.w_d = w_d
        # vehicle with brake / rolling resistance (stick-slip)
        w_v = self.w_v
        resist = self.brake_cmd + self.roll_torque
        F = T_d - self.T_grade          # drive torque net of the road grade (0 on the flat)
        energy = self.energy_dissipated
        if w_v == 0.0 and -resist <= F <= resist:
            self.vehicle_stuck = True
            self.T_v = F
        else:
            self.vehicle_stuck = False
            if w_v > 0.0 or (w_v == 0.0 and F > 0.0):
                T_v = resist
            else:
                T_v = -resist
            self.T_v = T_v
            w_new = w_v + h * (F - T_v) / self.J_v
            if w_v * w_new < 0.0 or (w_v == 0.0 and (F - T_v) * w_new < 0.0):
                w_new = 0.0
            self.w_v = w_new
            w_v = w_new
            energy += h * abs(w_new) * resist
        self.twist += h * (w_d - w_v)
        # energy bookkeeping (diagnostic, for the conservation test)
        s1 = w_ps - i1 * w_d
        s2 = w_ps - i2 * w_d
        dv = w_d - w_v
        self.energy_dissipated = energy + h * (T1 * s1 + T2 * s2 + self.c_d * dv * dv)
        self.work_in += h * T_ps * w_ps

    def _power_source_substep(self, h: float) -> None:
        ps = self.params.power_source
        lim = ps.torque_limit
        if self.ps_mode == PS_TORQUE:
            demand = self.ps_torque_cmd
        elif self.ps_mode == PS_SPEED:
            err = self.ps_speed_cmd - self.w_ps
            demand = ps.speed_kp * err + self.ps_integral
            if -lim < demand < lim:                   # conditional integration (anti-windup)
                self.ps_integral += ps.speed_ki * err * h
        else:
            demand = 0.0
        if self.engine is not None and self.ps_mode != PS_SPEED:
            demand = self.engine.torque_demand(demand, self.w_ps, h)   # engine-like source
        if demand > lim:
            demand = lim
        elif demand < -lim:
            demand = -lim
        self.T_ps += (demand - self.T_ps) * (h / ps.torque_tau)

    def _thermal_substep(self, h: float) -> None:
        """Friction power |T_c slip| [W] into each clutch's surface node (plant_sim.thermal)."""
        th1 = self.thermal1
        th2 = self.thermal2
        # a fault (hot_disk) may have moved temp1/2: the surface node follows that injection
        th1.T_s = self.temp1
        th2.T_s = self.temp2
        p1 = self.T_c1 * (self.w_ps - self.i1 * self.w_d)
        p2 = self.T_c2 * (self.w_ps - self.i2 * self.w_d)
        th1.step(p1 if p1 >= 0.0 else -p1, h)
        th2.step(p2 if p2 >= 0.0 else -p2, h)
        self.temp1 = th1.T_s
        self.temp2 = th2.T_s

    def step(self) -> None:
        """Advance the bench by one 0.5 ms tick (``substeps`` internal steps)."""
        h = self.h
        pack = self.pack
        f1 = self.friction1
        f2 = self.friction2
        act1 = self.act1
        act2 = self.act2
        i1 = self.i1
        i2 = self.i2
        # the substeps and models bound once per tick, not once per substep
        normal_force = pack.normal_force
        mu1_of = f1.kinetic_static
        mu2_of = f2.kinetic_static
        power_source = self._power_source_substep
        drivetrain = self._drivetrain_substep
        actuator = self._actuator_substep
        thermal = self._thermal_substep
        for _ in range(self.substeps):
            N1 = normal_force(act1.x)
            N2 = normal_force(act2.x)
            self.N1 = N1
            self.N2 = N2
            w_ps = self.w_ps
            w_d = self.w_d
            s1 = w_ps - i1 * w_d
            s2 = w_ps - i2 * w_d
            # also the static mu at the same temperature and N, for _clutch_torques
            self.mu1 = mu1_of(s1 if s1 >= 0.0 else -s1, self.temp1, N1)
            self.mu2 = mu2_of(s2 if s2 >= 0.0 else -s2, self.temp2, N2)
            power_source(h)
            drivetrain(h)
            # act.x has not moved since N1/N2 were computed above
            actuator(act1, N1, self.T_c1, h)
            actuator(act2, N2, self.T_c2, h)
            thermal(h)
        # self-locking (constraint 1 violated): the ramp closes itself under positive torque
        if self.T_c1 > 0.0 and not self.stuck1 and pack.self_locks(self.mu1):
            if not self.flags & FLAG_SELF_LOCK_C1:
                self.self_lock_events += 1
            self.flags |= FLAG_SELF_LOCK_C1
        if self.T_c2 > 0.0 and not self.stuck2 and pack.self_locks(self.mu2):
            if not self.flags & FLAG_SELF_LOCK_C2:
                self.self_lock_events += 1
            self.flags |= FLAG_SELF_LOCK_C2
        self.t += self.tick_s
        self.tick += 1

    # ------------------------------------------------------------------------------------
    @property
    def w_c1(self) -> float:
        """Clutch shaft 1 speed [rad/s] (gear fixed on the bench)."""
        return self.i1 * self.w_d

    @property
    def w_c2(self) -> float:
        return self.i2 * self.w_d

    def kinetic_energy(self) -> float:
        """Kinetic + drive-shaft strain energy of the drivetrain [J] (actuators excluded)."""
        return (0.5 * self.J_ps * self.w_ps ** 2 + 0.5 * self.J_out * self.w_d ** 2
                + 0.5 * self.J_v * self.w_v ** 2 + 0.5 * self.k_d * self.twist ** 2)
