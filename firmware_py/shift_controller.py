"""Inertia-phase H-infinity loop-shaping shift controller: the runtime (paper sec 3.2.2).

Runs the discrete controller K = W K_inf (eq 29) synthesised offline by tools/design/hinf.py and
exported to firmware_py/generated/hinf_coefficients.json (schema "brdct-hinf/1"), as the
cascade it was designed as (identical to the single state space A, B, C, D in the file when
no limit is active; tools/design/hinf.py checks this to 1e-9):

    e        = [slip_ref - slip, T_d_ref - T_d]                 (rad/s, Nm)
    q        = K_inf_neg(e)          stable H-inf part (states x_k)
    w_slip   = W_slip(q[0]),  w_Td = W_Td(q[1])   weights with the integrators (x_s, x_t)
    T_c2_cmd = clamp(T_c2_ff + w_Td)
    T_ps_cmd = clamp(T_ps_ff + w_slip + d12 (T_c2_cmd - T_c2_ff))  static decoupler W_dec

Saturation and anti-windup (why this way):
* The decoupler acts on the clutch torque actually commanded (after its clamp), so a clamped
  T_c2 does not leak the unrealised clutch demand into T_ps and disturb the slip.
* Back-calculation on the weights, the parts that integrate: x+ = A x + B q + l (w_sat - w),
  with w_sat the part of the clamped command that belongs to the channel. While clamped, the
  channel's integrator mode tracks the applied command with time constant 1/(3 w_c) (gain l
  placed offline), so it neither winds up nor loses its state; without saturation the term
  is zero. K_inf is stable and never sees the limit. The conditioning technique (Hanus) was
  not used because the drive-torque weight is strictly proper (no invertible D) and it would
  fix the tracking time to the weight's zero (1/w_I = 0.16 s), too slow.

Bumpless entry: :meth:`HinfShiftController.enter` sets x_k = 0 (the references start at the
measured values, e = 0, so q = 0 is stationary) and each weight state to
x0 = m (w_now), the least-squares solution of min |(A - I) x0|^2 + eps |x0|^2 subject to
C x0 = w_now (precomputed at load time with numpy), where w_now is the channel output that
reproduces the commands applied before entry. The first output equals those commands and
the state is stationary.

K_inf_neg runs in the real modal basis the synthesis tool exports (structure.K_inf_neg_modal:
1x1 and 2x2 real Jordan blocks, x_k = T z; same transfer function, ~4 multiply-adds per state
instead of a dense 16 x 16 update; tests/test_hinf_modal.py checks the frequency response and a
time run against the dense form). ``realisation="dense"`` keeps the dense form for comparison.

The per-tick path (:meth:`step`) uses preallocated Python lists and floats only. This module
imports neither tools/ nor plant_sim/; numpy is used only while loading.

Straight-line kernels: at load time the modal K_inf_neg update and the weights' output and
update are generated as straight-line Python with the coefficients as literals (like the
codecs, brdct_common/codec.py): the same multiplications and additions in the same order as
the loops they replace (``repr`` of a float reads back as the same float, and Python
evaluates ``a + b * x + c * y`` left to right, as the loop accumulates), so every result is
the same float, with no list indexing or loop bookkeeping per coefficient (the inertia
phase's H-inf controller was the firmware's largest code there: 1675 of ~16500 bytecodes per
lockstep tick before, 895 after; `python -m tools.benchmarks.tick_instructions --opcodes`).
tests/test_hinf_kernels.py checks them bit for bit against the loops.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

def _lit(v: float) -> str:
    """A float coefficient as a source literal that reads back as the same float."""
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"non-finite coefficient {v!r}")
    return f"({v!r})"


def _compile(source: str, name: str, namespace: dict, what: str):
    """``name`` from ``source``; its file name puts it under firmware_py/ (the allocation
    tracer's scope, tests/_alloc.py) without naming a real file."""
    exec(compile(source, str(Path(__file__).resolve().parent / f"<hinf {what}>"), "exec"), namespace)
    return namespace[name]


SCHEMA = "brdct-hinf/1"
TS_S = 0.0005
DEFAULT_COEFFICIENTS = Path(__file__).resolve().parent / "generated" / "hinf_coefficients.json"


@dataclass(frozen=True)
class StateSpaceBlock:
    """Discrete state space (tuples of tuples of floats)."""

    A: tuple
    B: tuple
    C: tuple
    D: tuple

    @property
    def n(self) -> int:
        """Order."""
        return len(self.A)


@dataclass(frozen=True)
class ModalBlock:
    """Real modal form of a 2-in 2-out block: x = T z, z+ = M z + B e, q = C z + D e with
    M = blockdiag(blocks); a block (l,) is 1x1 lambda, (a, b) is 2x2 [[a, b], [-b, a]]."""

    blocks: tuple
    B: tuple
    C: tuple
    D: tuple
    T: tuple
    eigenvector_condition: float

    @property
    def n(self) -> int:
        return len(self.T)


@dataclass(frozen=True)
class HinfCoefficients:
    """Validated discrete controller; units in the module docstring.

    K: the whole controller (2 in, 2 out); K_inf_neg (2 in, 2 out), W_slip and W_Td (SISO)
    with their anti-windup gains l_slip, l_Td (n x 1) and the decoupler gain d12: the cascade
    the runtime executes.
    """

    Ts_s: float
    K: StateSpaceBlock
    K_inf_neg: StateSpaceBlock
    W_slip: StateSpaceBlock
    W_Td: StateSpaceBlock
    l_slip: tuple
    l_Td: tuple
    d12: float
    T_ps_limits_Nm: tuple
    T_c2_limits_Nm: tuple
    gamma: float
    gamma_min: float
    source: str
    K_inf_neg_modal: ModalBlock | None = None

    @property
    def n_states(self) -> int:
        """Order of the runtime cascade."""
        return self.K_inf_neg.n + self.W_slip.n + self.W_Td.n


def _matrix(doc: dict, name: str, rows: int | None, cols: int, source: str, label: str = "") -> tuple:
    """Validate doc[name] as a rows x cols matrix of finite floats; errors name label+name."""
    field = label + name
    if name not in doc:
        raise ValueError(f"{source}: missing field '{field}'")
    m = doc[name]
    if not isinstance(m, list) or (rows is not None and len(m) != rows):
        raise ValueError(f"{source}: field '{field}' must be a list of {rows} rows, got {type(m).__name__} "
                         f"of length {len(m) if isinstance(m, list) else '-'}")
    out = []
    for r, row in enumerate(m):
        if not isinstance(row, list) or len(row) != cols:
            raise ValueError(f"{source}: field '{field}' row {r} must have {cols} entries")
        vals = []
        for c, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ValueError(f"{source}: field '{field}[{r}][{c}]' must be a finite number, got {v!r}")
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


def _number(doc: dict, name: str, source: str, label: str = "") -> float:
    v = doc.get(name)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ValueError(f"{source}: field '{label}{name}' must be a finite number, got {v!r}")
    return float(v)


def _block(doc: dict, label: str, nin: int, nout: int, source: str) -> StateSpaceBlock:
    A_raw = doc.get("A")
    if not isinstance(A_raw, list) or len(A_raw) == 0:
        raise ValueError(f"{source}: field '{label}A' must be a non-empty square matrix")
    n = len(A_raw)
    return StateSpaceBlock(
        A=_matrix(doc, "A", n, n, source, label),
        B=_matrix(doc, "B", n, nin, source, label),
        C=_matrix(doc, "C", nout, n, source, label),
        D=_matrix(doc, "D", nout, nin, source, label),
    )


def _modal(doc: dict, n: int, source: str, label: str) -> ModalBlock:
    """Validate a real modal block of order n (structure of the blocks, sizes, finiteness)."""
    blocks = doc.get("blocks")
    if not isinstance(blocks, list) or not blocks:
        raise ValueError(f"{source}: field '{label}blocks' must be a non-empty list of [lambda] or [a, b]")
    out = []
    for i, blk in enumerate(blocks):
        if (not isinstance(blk, list) or len(blk) not in (1, 2)
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in blk)
                or (len(blk) == 2 and blk[1] <= 0.0)):
            raise ValueError(f"{source}: field '{label}blocks[{i}]' must be [lambda] or [a, b] with b > 0, got {blk!r}")
        out.append(tuple(float(v) for v in blk))
    if sum(len(b) for b in out) != n:
        raise ValueError(f"{source}: field '{label}blocks' has order {sum(len(b) for b in out)}, the block has {n}")
    cond = _number(doc, "eigenvector_condition", source, label)
    return ModalBlock(blocks=tuple(out), B=_matrix(doc, "B", n, 2, source, label),
                      C=_matrix(doc, "C", 2, n, source, label), D=_matrix(doc, "D", 2, 2, source, label),
                      T=_matrix(doc, "T", n, n, source, label), eigenvector_condition=cond)


def _sub(doc: dict, name: str, source: str, label: str = "") -> dict:
    v = doc.get(name)
    if not isinstance(v, dict):
        raise ValueError(f"{source}: missing field '{label}{name}' (object)")
    return v


def coefficients_from_document(doc: dict, source: str = "<document>") -> HinfCoefficients:
    """Validate a parsed brdct-hinf/1 document (schema, dimensions, finiteness, Ts)."""
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: top level must be a JSON object")
    if doc.get("schema") != SCHEMA:
        raise ValueError(f"{source}: field 'schema' must be {SCHEMA!r}, got {doc.get('schema')!r}")
    ts = _number(doc, "Ts_s", source)
    if abs(ts - TS_S) > 1e-12:
        raise ValueError(f"{source}: field 'Ts_s' must be {TS_S}, got {ts!r}")
    K = _block(doc, "", 2, 2, source)
    st = _sub(doc, "structure", source)
    K_inf = _block(_sub(st, "K_inf_neg", source, "structure."), "structure.K_inf_neg.", 2, 2, source)
    K_modal = _modal(_sub(st, "K_inf_neg_modal", source, "structure."), K_inf.n, source,
                     "structure.K_inf_neg_modal.")
    ws_doc = _sub(st, "W_slip", source, "structure.")
    wt_doc = _sub(st, "W_Td", source, "structure.")
    W_slip = _block(ws_doc, "structure.W_slip.", 1, 1, source)
    W_Td = _block(wt_doc, "structure.W_Td.", 1, 1, source)
    l_slip = _matrix(ws_doc, "l_aw", W_slip.n, 1, source, "structure.W_slip.")
    l_Td = _matrix(wt_doc, "l_aw", W_Td.n, 1, source, "structure.W_Td.")
    d12 = _number(st, "decoupler_d12", source, "structure.")
    if K.n != K_inf.n + W_slip.n + W_Td.n:
        raise ValueError(f"{source}: field 'A' has order {K.n}, but the cascade in 'structure' has order "
                         f"{K_inf.n + W_slip.n + W_Td.n}")
    gamma = _number(doc, "gamma", source)
    gamma_min = _number(doc, "gamma_min", source)
    if not 1.0 <= gamma_min <= gamma:
        raise ValueError(f"{source}: fields 'gamma_min'/'gamma' must satisfy 1 <= gamma_min <= gamma, "
                         f"got {gamma_min!r}, {gamma!r}")
    return HinfCoefficients(
        Ts_s=ts, K=K, K_inf_neg=K_inf, W_slip=W_slip, W_Td=W_Td,
        l_slip=tuple(r[0] for r in l_slip), l_Td=tuple(r[0] for r in l_Td), d12=d12,
        T_ps_limits_Nm=_limits(doc, "T_ps", source),
        T_c2_limits_Nm=_limits(doc, "T_c2", source),
        gamma=gamma, gamma_min=gamma_min, source=source, K_inf_neg_modal=K_modal,
    )


def load_hinf_coefficients(path: str | Path = DEFAULT_COEFFICIENTS) -> HinfCoefficients:
    """Load and validate the generated coefficient file; errors name the file and field."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    return coefficients_from_document(doc, str(path))


def _entry_map(block: StateSpaceBlock) -> list:
    """m (n): x0 = m w is a stationary state ((A - I) x0 = 0) with output C x0 = w (SISO block,
    load time). With an integrator, x0 lies on the eigenvector of the eigenvalue 1 (the null
    space of A - I, from the SVD), which is exactly stationary; otherwise the least-squares
    solution of min |(A-I)x0|^2 + eps|x0|^2 s.t. C x0 = w."""
    import numpy as np  # load time only

    A = np.array(block.A)
    C = np.array(block.C)
    n = A.shape[0]
    AmI = A - np.eye(n)
    _u, sv, vt = np.linalg.svd(AmI)
    v = vt[-1]
    cv = float(C[0] @ v)
    if sv[-1] < 1e-9 * max(float(sv[0]), 1e-30) and (n == 1 or sv[-2] > 1e-6 * float(sv[0])) \
            and abs(cv) > 1e-9 * float(np.linalg.norm(C)):
        return [float(x) for x in v / cv]
    H = AmI.T @ AmI
    H = H + 1e-9 * max(float(np.max(np.diag(H))), 1e-30) * np.eye(n)
    kkt = np.block([[H, C.T], [C, np.zeros((1, 1))]])
    rhs = np.vstack([np.zeros((n, 1)), np.ones((1, 1))])
    sol = np.linalg.solve(kkt, rhs)
    return [float(v) for v in sol[:n, 0]]


class _Siso:
    """Preallocated SISO discrete state space with back-calculation (per-tick helper)."""

    def __init__(self, block: StateSpaceBlock, l_aw: tuple, anti_windup: bool):
        self.n = block.n
        self.A = [list(r) for r in block.A]
        self.B = [r[0] for r in block.B]
        self.C = list(block.C[0])
        self.D = block.D[0][0]
        self.L = [(v if anti_windup else 0.0) for v in l_aw]
        self.m = _entry_map(block)
        self.x = [0.0] * self.n
        self.xn = [0.0] * self.n
        # straight-line output and update (module docstring); instance attributes shadow the
        # loop forms below, which stay as their definition (tests/test_hinf_kernels.py)
        self.output = self._output_kernel()
        self.update = self._update_kernel()

    def __getstate__(self) -> dict:       # see HinfShiftController.__getstate__
        state = dict(self.__dict__)
        state.pop("output", None)
        state.pop("update", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.output = self._output_kernel()
        self.update = self._update_kernel()

    def _output_kernel(self):
        terms = "".join(f" + {_lit(self.C[i])} * x[{i}]" for i in range(self.n))
        self.output_source = f"def output(q):\n    x = _x\n    return {_lit(self.D)} * q{terms}\n"
        return _compile(self.output_source, "output", {"_x": self.x}, "weight output")

    def _update_kernel(self):
        n = self.n
        src = ["def update(q, dw):", "    x = _x"]
        src += [f"    x{j} = x[{j}]" for j in range(n)]
        for i in range(n):
            row = self.A[i]
            terms = "".join(f" + {_lit(row[j])} * x{j}" for j in range(n))
            src.append(f"    n{i} = {_lit(self.B[i])} * q + {_lit(self.L[i])} * dw{terms}")
        src += [f"    x[{i}] = n{i}" for i in range(n)]
        self.update_source = "\n".join(src) + "\n"
        return _compile(self.update_source, "update", {"_x": self.x}, "weight update")

    def output(self, q: float) -> float:
        x = self.x
        C = self.C
        acc = self.D * q
        for i in range(self.n):
            acc += C[i] * x[i]
        return acc

    def update(self, q: float, dw: float) -> None:
        x = self.x
        xn = self.xn
        A = self.A
        B = self.B
        L = self.L
        n = self.n
        for i in range(n):
            row = A[i]
            acc = B[i] * q + L[i] * dw
            for j in range(n):
                acc += row[j] * x[j]
            xn[i] = acc
        for i in range(n):
            x[i] = xn[i]

    def set_output(self, w: float) -> None:
        m = self.m
        x = self.x
        for i in range(self.n):
            x[i] = m[i] * w

    def zero(self) -> None:
        x = self.x
        for i in range(self.n):
            x[i] = 0.0


class HinfShiftController:
    """Fixed-size discrete H-infinity shift controller for the inertia phase.

    After :meth:`step`, ``T_ps_cmd`` and ``T_c2_cmd`` hold the saturated commands [Nm];
    ``saturated`` is True when either was clamped this tick. ``anti_windup=False`` runs the
    same linear controller followed by a plain clamp (comparison baseline only).
    """

    def __init__(self, coeffs: HinfCoefficients, anti_windup: bool = True, realisation: str = "modal"):
        if realisation not in ("modal", "dense"):
            raise ValueError(f"HinfShiftController: realisation must be 'modal' or 'dense', got {realisation!r}")
        if realisation == "modal" and coeffs.K_inf_neg_modal is None:
            raise ValueError(f"{coeffs.source}: no structure.K_inf_neg_modal for the modal realisation")
        self.coeffs = coeffs
        self.anti_windup = anti_windup
        self.realisation = realisation
        self._modal = realisation == "modal"
        self._init_modal(coeffs.K_inf_neg_modal)
        k = coeffs.K_inf_neg
        self._nk = k.n
        self._Ak = [list(r) for r in k.A]
        self._Bk0 = [r[0] for r in k.B]
        self._Bk1 = [r[1] for r in k.B]
        self._Ck0 = list(k.C[0])
        self._Ck1 = list(k.C[1])
        self._Dk00, self._Dk01 = k.D[0]
        self._Dk10, self._Dk11 = k.D[1]
        self._xk = [0.0] * k.n
        self._xkn = [0.0] * k.n
        self._dq0 = 0.0
        self._dq1 = 0.0
        self._ws = _Siso(coeffs.W_slip, coeffs.l_slip, anti_windup)
        self._wt = _Siso(coeffs.W_Td, coeffs.l_Td, anti_windup)
        self._d12 = coeffs.d12
        self._ps_lo, self._ps_hi = coeffs.T_ps_limits_Nm
        self._c2_lo, self._c2_hi = coeffs.T_c2_limits_Nm
        self.T_ps_cmd = 0.0
        self.T_c2_cmd = 0.0
        self.saturated = False
        if self._modal:
            # the instance attribute shadows the loop form of step (module docstring)
            self.step = self._modal_step_kernel()

    # copy / deepcopy / pickle: the kernels hold references to this instance's lists, so a
    # copy regenerates its own instead of sharing (or failing to pickle) the original's
    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("step", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self._modal:
            self.step = self._modal_step_kernel()

    def _modal_step_kernel(self):
        """:meth:`step` of the modal realisation as straight-line code (module docstring): the
        loops of :meth:`step` unrolled, coefficients as literals, the mode states still in
        ``_rz``/``_czr``/``_czi`` (reset, enter and the diagnostics use them)."""
        D00, D01, D10, D11 = self._mD
        src = ["def step(slip_ref, slip, T_d_ref, T_d, T_ps_ff, T_c2_ff):",
               "    e0 = slip_ref - slip",
               "    e1 = T_d_ref - T_d",
               f"    q0 = {_lit(D00)} * e0 + {_lit(D01)} * e1",
               f"    q1 = {_lit(D10)} * e0 + {_lit(D11)} * e1"]
        if self._nr:
            src.append("    rz = _rz")
        for i in range(self._nr):
            src += [f"    z = rz[{i}]",
                    f"    q0 += {_lit(self._rc0[i])} * z",
                    f"    q1 += {_lit(self._rc1[i])} * z",
                    f"    rz[{i}] = {_lit(self._rl[i])} * z + {_lit(self._rb0[i])} * e0 + {_lit(self._rb1[i])} * e1"]
        if self._nc:
            src += ["    czr = _czr", "    czi = _czi"]
        for i in range(self._nc):
            a = _lit(self._ca[i])
            b = _lit(self._cb[i])
            src += [f"    zr = czr[{i}]",
                    f"    zi = czi[{i}]",
                    f"    q0 += {_lit(self._cc0r[i])} * zr + {_lit(self._cc0i[i])} * zi",
                    f"    q1 += {_lit(self._cc1r[i])} * zr + {_lit(self._cc1i[i])} * zi",
                    f"    czr[{i}] = {a} * zr + {b} * zi + {_lit(self._cb0r[i])} * e0 + {_lit(self._cb1r[i])} * e1",
                    f"    czi[{i}] = {a} * zi - {b} * zr + {_lit(self._cb0i[i])} * e0 + {_lit(self._cb1i[i])} * e1"]
        src.append("    _finish(q0, q1, T_ps_ff, T_c2_ff)")
        self.kernel_source = "\n".join(src) + "\n"
        return _compile(self.kernel_source, "step",
                        {"_rz": self._rz, "_czr": self._czr, "_czi": self._czi,
                         "_finish": self._finish_step}, "K_inf_neg modal step")

    def _init_modal(self, m: ModalBlock | None) -> None:
        """Per-mode coefficient lists of the modal K_inf_neg (real modes, then complex pairs)."""
        self._rl, self._rb0, self._rb1, self._rc0, self._rc1, self._rz = [], [], [], [], [], []
        self._ca, self._cb = [], []
        self._cb0r, self._cb1r, self._cb0i, self._cb1i = [], [], [], []
        self._cc0r, self._cc1r, self._cc0i, self._cc1i = [], [], [], []
        self._czr, self._czi = [], []
        self._zi_real, self._zi_pair = [], []     # index into z (for the x = T z diagnostics)
        self._mD = (0.0, 0.0, 0.0, 0.0)
        self._T = ()
        if m is None:
            return
        k = 0
        for blk in m.blocks:
            if len(blk) == 1:
                self._rl.append(blk[0])
                self._rb0.append(m.B[k][0])
                self._rb1.append(m.B[k][1])
                self._rc0.append(m.C[0][k])
                self._rc1.append(m.C[1][k])
                self._rz.append(0.0)
                self._zi_real.append(k)
                k += 1
            else:
                self._ca.append(blk[0])
                self._cb.append(blk[1])
                self._cb0r.append(m.B[k][0])
                self._cb1r.append(m.B[k][1])
                self._cb0i.append(m.B[k + 1][0])
                self._cb1i.append(m.B[k + 1][1])
                self._cc0r.append(m.C[0][k])
                self._cc1r.append(m.C[1][k])
                self._cc0i.append(m.C[0][k + 1])
                self._cc1i.append(m.C[1][k + 1])
                self._czr.append(0.0)
                self._czi.append(0.0)
                self._zi_pair.append(k)
                k += 2
        self._nr = len(self._rl)
        self._nc = len(self._ca)
        self._mD = (m.D[0][0], m.D[0][1], m.D[1][0], m.D[1][1])
        self._T = m.T

    def _zero_modal(self) -> None:
        for i in range(len(self._rz)):
            self._rz[i] = 0.0
        for i in range(len(self._czr)):
            self._czr[i] = 0.0
            self._czi[i] = 0.0

    def k_inf_state(self) -> list:
        """State x of K_inf_neg in the synthesis basis (modal: x = T z); diagnostics only."""
        if not self._modal:
            return list(self._xk)
        z = [0.0] * len(self._T)
        for i, k in enumerate(self._zi_real):
            z[k] = self._rz[i]
        for i, k in enumerate(self._zi_pair):
            z[k] = self._czr[i]
            z[k + 1] = self._czi[i]
        return [sum(row[j] * z[j] for j in range(len(z))) for row in self._T]

    @property
    def n_states(self) -> int:
        """Controller order."""
        return self.coeffs.n_states

    def set_limits(self, T_ps_min: float, T_ps_max: float, T_c2_min: float, T_c2_max: float) -> None:
        """Change the command limits [Nm] (e.g. the power-source torque available now); they
        must lie inside the limits of the coefficient file. Allocation-free."""
        ps_lo, ps_hi = self.coeffs.T_ps_limits_Nm
        c2_lo, c2_hi = self.coeffs.T_c2_limits_Nm
        if not (ps_lo <= T_ps_min < T_ps_max <= ps_hi):
            raise ValueError(f"T_ps limits [{T_ps_min}, {T_ps_max}] Nm outside [{ps_lo}, {ps_hi}] Nm")
        if not (c2_lo <= T_c2_min < T_c2_max <= c2_hi):
            raise ValueError(f"T_c2 limits [{T_c2_min}, {T_c2_max}] Nm outside [{c2_lo}, {c2_hi}] Nm")
        self._ps_lo = T_ps_min
        self._ps_hi = T_ps_max
        self._c2_lo = T_c2_min
        self._c2_hi = T_c2_max

    def reset(self) -> None:
        """Zero the controller state and outputs."""
        xk = self._xk
        for i in range(self._nk):
            xk[i] = 0.0
        self._zero_modal()
        self._ws.zero()
        self._wt.zero()
        self.T_ps_cmd = 0.0
        self.T_c2_cmd = 0.0
        self.saturated = False

    def enter(self, slip: float, T_d: float, T_ps_now: float, T_c2_now: float,
              T_ps_ff: float, T_c2_ff: float) -> None:
        """Bumpless entry into the inertia phase.

        slip [rad/s] and T_d [Nm] are the measurements at entry (the references are planned to
        start there, so the entry error is zero); T_ps_now, T_c2_now [Nm] are the commands
        applied on the last tick; T_ps_ff, T_c2_ff [Nm] the feed-forward of the first tick.
        Sets the state so that the first outputs equal T_ps_now, T_c2_now (module docstring).
        """
        xk = self._xk
        for i in range(self._nk):
            xk[i] = 0.0
        self._zero_modal()
        w_td = T_c2_now - T_c2_ff
        w_slip = T_ps_now - T_ps_ff - self._d12 * w_td
        self._ws.set_output(w_slip)
        self._wt.set_output(w_td)
        self.T_ps_cmd = T_ps_now
        self.T_c2_cmd = T_c2_now
        self.saturated = False

    def step(self, slip_ref: float, slip: float, T_d_ref: float, T_d: float,
             T_ps_ff: float, T_c2_ff: float) -> None:
        """One 0.5 ms tick: slip [rad/s], drive torque [Nm], feed-forward torques [Nm].

        Writes ``T_ps_cmd``, ``T_c2_cmd`` (saturated, Nm). Allocation-free.
        """
        e0 = slip_ref - slip
        e1 = T_d_ref - T_d
        # stable H-inf part: output, then state update (it never sees the limits)
        if self._modal:
            # modal K_inf_neg (tools/design/hinf.py modal_realisation): per real mode
            # z+ = l z + b e, per complex pair [zr, zi]+ = [[a, b], [-b, a]] [zr, zi] + B e
            D00, D01, D10, D11 = self._mD
            q0 = D00 * e0 + D01 * e1
            q1 = D10 * e0 + D11 * e1
            rz = self._rz
            rl = self._rl
            rb0 = self._rb0
            rb1 = self._rb1
            rc0 = self._rc0
            rc1 = self._rc1
            for i in range(self._nr):
                z = rz[i]
                q0 += rc0[i] * z
                q1 += rc1[i] * z
                rz[i] = rl[i] * z + rb0[i] * e0 + rb1[i] * e1
            czr = self._czr
            czi = self._czi
            ca = self._ca
            cb = self._cb
            cb0r = self._cb0r
            cb1r = self._cb1r
            cb0i = self._cb0i
            cb1i = self._cb1i
            cc0r = self._cc0r
            cc1r = self._cc1r
            cc0i = self._cc0i
            cc1i = self._cc1i
            for i in range(self._nc):
                zr = czr[i]
                zi = czi[i]
                q0 += cc0r[i] * zr + cc0i[i] * zi
                q1 += cc1r[i] * zr + cc1i[i] * zi
                a = ca[i]
                b = cb[i]
                czr[i] = a * zr + b * zi + cb0r[i] * e0 + cb1r[i] * e1
                czi[i] = a * zi - b * zr + cb0i[i] * e0 + cb1i[i] * e1
        else:
            self._dense_k_inf(e0, e1)
            q0 = self._dq0
            q1 = self._dq1
        self._finish_step(q0, q1, T_ps_ff, T_c2_ff)

    def _dense_k_inf(self, e0: float, e1: float):
        """Dense K_inf_neg update in the synthesis basis (comparison path); q in _dq0, _dq1."""
        xk = self._xk
        xkn = self._xkn
        Ck0 = self._Ck0
        Ck1 = self._Ck1
        nk = self._nk
        q0 = self._Dk00 * e0 + self._Dk01 * e1
        q1 = self._Dk10 * e0 + self._Dk11 * e1
        for i in range(nk):
            xi = xk[i]
            q0 += Ck0[i] * xi
            q1 += Ck1[i] * xi
        Ak = self._Ak
        Bk0 = self._Bk0
        Bk1 = self._Bk1
        for i in range(nk):
            row = Ak[i]
            acc = Bk0[i] * e0 + Bk1[i] * e1
            for j in range(nk):
                acc += row[j] * xk[j]
            xkn[i] = acc
        for i in range(nk):
            xk[i] = xkn[i]
        self._dq0 = q0
        self._dq1 = q1

    def _finish_step(self, q0: float, q1: float, T_ps_ff: float, T_c2_ff: float) -> None:
        """Weights (integrators), decoupler, clamps and back-calculation. Allocation-free."""
        ws = self._ws
        wt = self._wt
        w0 = ws.output(q0)
        w1 = wt.output(q1)
        u1 = T_c2_ff + w1
        s1 = self._c2_lo if u1 < self._c2_lo else (self._c2_hi if u1 > self._c2_hi else u1)
        if self.anti_windup:
            u0 = T_ps_ff + w0 + self._d12 * (s1 - T_c2_ff)
        else:
            u0 = T_ps_ff + w0 + self._d12 * w1
        s0 = self._ps_lo if u0 < self._ps_lo else (self._ps_hi if u0 > self._ps_hi else u0)
        # back-calculation: realised channel outputs minus the unclamped ones
        ws.update(q0, s0 - u0)
        wt.update(q1, s1 - u1)
        self.T_ps_cmd = s0
        self.T_c2_cmd = s1
        self.saturated = s0 != u0 or s1 != u1

    def state_norm(self) -> float:
        """Euclidean norm of the whole controller state (diagnostics, not per tick)."""
        acc = 0.0
        for v in self.k_inf_state():
            acc += v * v
        for v in self._ws.x:
            acc += v * v
        for v in self._wt.x:
            acc += v * v
        return math.sqrt(acc)
