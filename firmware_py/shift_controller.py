"""Inertia-phase H-infinity loop-shaping shift controller: the runtime (paper sec 3.2.2).

Runs the discrete controller K = W K_inf (eq 29) synthesised offline by tools/hinf.py and
exported to firmware_py/generated/hinf_coefficients.json (schema "brdct-hinf/1"):

    e[k]      = [slip_ref - slip, T_d_ref - T_d]            (rad/s, Nm)
    du[k]     = C x[k] + D e[k]                             (Nm)
    u[k]      = u_ff[k] + du[k],  u_sat[k] = clamp(u[k])    (T_ps, T_c2 in Nm)
    x[k+1]    = A x[k] + B e[k] + L_aw (u_sat[k] - u[k])

Anti-windup: observer-form back-calculation (Astrom & Wittenmark; the conditioning technique
of Hanus et al. is its special case L_aw = B D^-1, which needs an invertible, well-conditioned
D - the Tustin D of this strictly proper K is tiny, so that case would have huge gains). L_aw
is computed offline so that A - L_aw C is Schur: while a command is clamped the controller
state follows the applied (saturated) command instead of integrating the error, and it stays
bounded. Without saturation the term is exactly zero, so the linear design is unchanged.

Bumpless entry: at :meth:`HinfShiftController.enter` the references start at the measured
values (e = 0), so the state is set to x0 = M_v (u_now - u_ff), the solution of
min |(A - I) x0|^2 + eps |x0|^2 subject to C x0 = u_now - u_ff (a least-squares map precomputed
at load time with numpy). The first output then equals the command applied before entry and
the state is as close to stationary as the output constraint allows.

The per-tick path (:meth:`step`) uses preallocated Python lists and floats only. This module
imports neither tools/ nor plant_sim/; numpy is used only while loading.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

SCHEMA = "brdct-hinf/1"
TS_S = 0.0005
DEFAULT_COEFFICIENTS = Path(__file__).resolve().parent / "generated" / "hinf_coefficients.json"


@dataclass(frozen=True)
class HinfCoefficients:
    """Validated discrete controller (tuples of tuples of floats; units in the module doc)."""

    Ts_s: float
    A: tuple
    B: tuple
    C: tuple
    D: tuple
    L_aw: tuple
    T_ps_limits_Nm: tuple
    T_c2_limits_Nm: tuple
    gamma: float
    gamma_min: float
    source: str

    @property
    def n_states(self) -> int:
        """Controller order."""
        return len(self.A)


def _matrix(doc: dict, name: str, rows: int | None, cols: int, source: str) -> tuple:
    if name not in doc:
        raise ValueError(f"{source}: missing field '{name}'")
    m = doc[name]
    if not isinstance(m, list) or (rows is not None and len(m) != rows):
        raise ValueError(f"{source}: field '{name}' must be a list of {rows} rows, got {type(m).__name__} "
                         f"of length {len(m) if isinstance(m, list) else '-'}")
    out = []
    for r, row in enumerate(m):
        if not isinstance(row, list) or len(row) != cols:
            raise ValueError(f"{source}: field '{name}' row {r} must have {cols} entries")
        vals = []
        for c, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ValueError(f"{source}: field '{name}[{r}][{c}]' must be a finite number, got {v!r}")
            vals.append(float(v))
        out.append(tuple(vals))
    return tuple(out)


def _limits(doc: dict, name: str, source: str) -> tuple:
    lim = doc.get("output_limits_Nm")
    if not isinstance(lim, dict) or name not in lim:
        raise ValueError(f"{source}: missing field 'output_limits_Nm.{name}'")
    v = lim[name]
    if (not isinstance(v, list) or len(v) != 2
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
            or not v[0] < v[1]):
        raise ValueError(f"{source}: field 'output_limits_Nm.{name}' must be [low, high] with low < high, got {v!r}")
    return (float(v[0]), float(v[1]))


def _number(doc: dict, name: str, source: str) -> float:
    v = doc.get(name)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ValueError(f"{source}: field '{name}' must be a finite number, got {v!r}")
    return float(v)


def coefficients_from_document(doc: dict, source: str = "<document>") -> HinfCoefficients:
    """Validate a parsed brdct-hinf/1 document (schema, dimensions, finiteness, Ts)."""
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: top level must be a JSON object")
    if doc.get("schema") != SCHEMA:
        raise ValueError(f"{source}: field 'schema' must be {SCHEMA!r}, got {doc.get('schema')!r}")
    ts = _number(doc, "Ts_s", source)
    if abs(ts - TS_S) > 1e-12:
        raise ValueError(f"{source}: field 'Ts_s' must be {TS_S}, got {ts!r}")
    A_raw = doc.get("A")
    if not isinstance(A_raw, list) or len(A_raw) == 0:
        raise ValueError(f"{source}: field 'A' must be a non-empty square matrix")
    n = len(A_raw)
    A = _matrix(doc, "A", n, n, source)
    B = _matrix(doc, "B", n, 2, source)
    C = _matrix(doc, "C", 2, n, source)
    D = _matrix(doc, "D", 2, 2, source)
    L_aw = _matrix(doc, "L_aw", n, 2, source)
    gamma = _number(doc, "gamma", source)
    gamma_min = _number(doc, "gamma_min", source)
    if not 1.0 <= gamma_min <= gamma:
        raise ValueError(f"{source}: fields 'gamma_min'/'gamma' must satisfy 1 <= gamma_min <= gamma, "
                         f"got {gamma_min!r}, {gamma!r}")
    return HinfCoefficients(
        Ts_s=ts, A=A, B=B, C=C, D=D, L_aw=L_aw,
        T_ps_limits_Nm=_limits(doc, "T_ps", source),
        T_c2_limits_Nm=_limits(doc, "T_c2", source),
        gamma=gamma, gamma_min=gamma_min, source=source,
    )


def load_hinf_coefficients(path: str | Path = DEFAULT_COEFFICIENTS) -> HinfCoefficients:
    """Load and validate the generated coefficient file; errors name the file and field."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    return coefficients_from_document(doc, str(path))


def _entry_map(coeffs: HinfCoefficients) -> list:
    """M_v (n x 2): x0 = M_v v0 minimises |(A-I)x0|^2 + eps|x0|^2 s.t. C x0 = v0 (load time)."""
    import numpy as np  # load time only

    A = np.array(coeffs.A)
    C = np.array(coeffs.C)
    n = A.shape[0]
    AmI = A - np.eye(n)
    H = AmI.T @ AmI
    H = H + 1e-9 * max(float(np.max(np.diag(H))), 1e-30) * np.eye(n)
    kkt = np.block([[H, C.T], [C, np.zeros((2, 2))]])
    rhs = np.vstack([np.zeros((n, 2)), np.eye(2)])
    sol = np.linalg.solve(kkt, rhs)
    return [[float(v) for v in row] for row in sol[:n, :]]


class HinfShiftController:
    """Fixed-size discrete H-infinity shift controller for the inertia phase.

    After :meth:`step`, ``T_ps_cmd`` and ``T_c2_cmd`` hold the saturated commands [Nm];
    ``saturated`` is True when either was clamped this tick. ``anti_windup=False`` disables the
    back-calculation (for comparison only).
    """

    def __init__(self, coeffs: HinfCoefficients, anti_windup: bool = True):
        self.coeffs = coeffs
        n = coeffs.n_states
        self.n = n
        self._A = [list(r) for r in coeffs.A]
        self._B0 = [r[0] for r in coeffs.B]
        self._B1 = [r[1] for r in coeffs.B]
        self._C0 = list(coeffs.C[0])
        self._C1 = list(coeffs.C[1])
        self._D00, self._D01 = coeffs.D[0]
        self._D10, self._D11 = coeffs.D[1]
        aw = 1.0 if anti_windup else 0.0
        self._L0 = [aw * r[0] for r in coeffs.L_aw]
        self._L1 = [aw * r[1] for r in coeffs.L_aw]
        self._Mv0 = [0.0] * n
        self._Mv1 = [0.0] * n
        for i, row in enumerate(_entry_map(coeffs)):
            self._Mv0[i] = row[0]
            self._Mv1[i] = row[1]
        self._ps_lo, self._ps_hi = coeffs.T_ps_limits_Nm
        self._c2_lo, self._c2_hi = coeffs.T_c2_limits_Nm
        self._x = [0.0] * n
        self._xn = [0.0] * n
        self.T_ps_cmd = 0.0
        self.T_c2_cmd = 0.0
        self.delta_T_ps = 0.0
        self.delta_T_c2 = 0.0
        self.saturated = False

    def reset(self) -> None:
        """Zero the controller state and outputs."""
        x = self._x
        for i in range(self.n):
            x[i] = 0.0
        self.T_ps_cmd = 0.0
        self.T_c2_cmd = 0.0
        self.delta_T_ps = 0.0
        self.delta_T_c2 = 0.0
        self.saturated = False

    def enter(self, slip: float, T_d: float, T_ps_now: float, T_c2_now: float,
              T_ps_ff: float, T_c2_ff: float) -> None:
        """Bumpless entry into the inertia phase.

        slip [rad/s] and T_d [Nm] are the measurements at entry (the references are planned to
        start there, so the entry error is zero); T_ps_now, T_c2_now [Nm] are the commands
        applied on the last tick; T_ps_ff, T_c2_ff [Nm] the feed-forward of the first tick.
        Sets the state so that the controller output plus feed-forward equals the applied
        commands (see the module docstring).
        """
        v0 = T_ps_now - T_ps_ff
        v1 = T_c2_now - T_c2_ff
        x = self._x
        Mv0 = self._Mv0
        Mv1 = self._Mv1
        for i in range(self.n):
            x[i] = Mv0[i] * v0 + Mv1[i] * v1
        self.T_ps_cmd = T_ps_now
        self.T_c2_cmd = T_c2_now
        self.delta_T_ps = v0
        self.delta_T_c2 = v1
        self.saturated = False

    def step(self, slip_ref: float, slip: float, T_d_ref: float, T_d: float,
             T_ps_ff: float, T_c2_ff: float) -> None:
        """One 0.5 ms tick: slip [rad/s], drive torque [Nm], feed-forward torques [Nm].

        Writes ``T_ps_cmd``, ``T_c2_cmd`` (saturated, Nm). Allocation-free.
        """
        e0 = slip_ref - slip
        e1 = T_d_ref - T_d
        x = self._x
        xn = self._xn
        C0 = self._C0
        C1 = self._C1
        n = self.n
        v0 = self._D00 * e0 + self._D01 * e1
        v1 = self._D10 * e0 + self._D11 * e1
        for i in range(n):
            xi = x[i]
            v0 += C0[i] * xi
            v1 += C1[i] * xi
        u0 = T_ps_ff + v0
        u1 = T_c2_ff + v1
        s0 = self._ps_lo if u0 < self._ps_lo else (self._ps_hi if u0 > self._ps_hi else u0)
        s1 = self._c2_lo if u1 < self._c2_lo else (self._c2_hi if u1 > self._c2_hi else u1)
        d0 = s0 - u0
        d1 = s1 - u1
        A = self._A
        B0 = self._B0
        B1 = self._B1
        L0 = self._L0
        L1 = self._L1
        for i in range(n):
            row = A[i]
            acc = B0[i] * e0 + B1[i] * e1 + L0[i] * d0 + L1[i] * d1
            for j in range(n):
                acc += row[j] * x[j]
            xn[i] = acc
        for i in range(n):
            x[i] = xn[i]
        self.delta_T_ps = v0
        self.delta_T_c2 = v1
        self.T_ps_cmd = s0
        self.T_c2_cmd = s1
        self.saturated = d0 != 0.0 or d1 != 0.0

    def state_norm(self) -> float:
        """Euclidean norm of the controller state (diagnostics, not per tick)."""
        return math.sqrt(sum(v * v for v in self._x))
