"""The twin's tiers L0, L1 and L2 and their gait, compiled with numba: one row of parameters per design.

A line-by-line port of the readable reference, which stays authoritative:
:class:`worm_sim.tiers.dynamic.DynamicTier` (L2), :mod:`worm_sim.tiers.quasistatic` (L0, L1)
and the shared physics of :class:`worm_sim.tiers.base.Tier`, the effects they call (bellows,
cellular, pneumatics, friction, payload, incline), :meth:`worm_sim.twin.Twin.step` with its
validity observation, :class:`worm_sim.gait.GaitSequencer` and :func:`worm_sim.runner.run`
(closed loop for L2; for L0/L1 one closed-loop cycle for the period, then per-cycle
quasi-static evaluation). The order of every floating-point operation is the reference's, so
the two agree to round-off (``tests/sim/test_batch.py`` holds them to 1e-9 relative on every
per-cycle figure).

Scope (checked in :mod:`worm_sim.batch.designs`, which builds the rows): the linear bellows
(a reduced model's count and compliance; no nonlinear bellow curve), the cellular maps at the
casing stop (the paper's gains or a reduced model's tables read there) or no cellular
effect, dynamic, ideal or
no pneumatics, Coulomb or ideal friction; no contact3d (L3). Columns are named by the scene
keys in :data:`COLUMNS`; model choices are codes (:data:`PNEUMATICS_CODES`,
:data:`FRICTION_CODES`).

Outputs per design: one row of :data:`RECORD` per completed cycle, SI units, and one row of
:data:`STATUS`. JIT compilation is cached on disk (``cache=True``): it is paid once per
machine (15 to 30 s on this 2-core machine), then loading takes about a second.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..effects.pneumatics import STANDARD_ATMOSPHERE_PA
from ..effects.roles import IDEAL_HOLD_N
from ..tiers.base import BODY_LENGTH_FACTOR, PRESSURE_TOLERANCE, VELOCITY_BOUND_M_S
from ..tiers.dynamic import GROW, MIN_STEP_S, POSITION_RTOL, PRESSURE_RTOL, SHRINK
from ..tiers.quasistatic import TIE_N

#: input columns, by scene key; ``cellular.present`` is 1.0 when the scene has the effect
COLUMNS = (
    "robot.rest_length_m", "robot.front_mass_kg", "robot.rear_mass_kg", "robot.gravity_m_s2",
    "gait.target_pressure_pa", "gait.vent_pressure_pa", "gait.settle_rate_m_s",
    "gait.settle_time_s", "gait.inflate_duty", "gait.inflate_timeout_s",
    "gait.elongated_timeout_s", "gait.deflate_timeout_s", "gait.contracted_timeout_s",
    "bellows.count", "bellows.compliance_m_per_pa", "bellows.effective_area_m2",
    "bellows.damping_n_s_per_m", "bellows.bellow_stroke_limit_m",
    "cellular.present", "cellular.gap_m", "cellular.input_max_m", "cellular.cs2_output_at_max_m",
    "cellular.cs1_lift_low_at_max_m", "cellular.cs1_lift_high_at_max_m",
    "pneumatics.model", "pneumatics.ideal_pressure_pa", "pneumatics.ideal_time_constant_s",
    "pneumatics.pump_free_flow_m3_s", "pneumatics.pump_stall_pa", "pneumatics.chamber_volume_m3",
    "pneumatics.orifice_diameter_m", "pneumatics.orifice_cd", "pneumatics.leak_m3_per_s_pa",
    "pneumatics.atmosphere_pa", "pneumatics.air_density_kg_m3",
    "friction.model", "friction.mu_static_pad", "friction.mu_kinetic_pad",
    "friction.mu_static_casing", "friction.mu_kinetic_casing",
    "payload.front_kg", "payload.rear_kg", "incline.angle_deg",
)
#: codes of ``pneumatics.model`` (0: the scene has no pneumatics) and ``friction.model``
#: (0: no friction effect, ideal anchoring as in the reference)
PNEUMATICS_CODES = {"none": 0.0, "ideal": 1.0, "dynamic": 2.0}
FRICTION_CODES = {"none": 0.0, "ideal": 1.0, "coulomb": 2.0}
#: per-cycle outputs [m, m, m, m, m, Pa, s]
RECORD = ("displacement_m", "elongation_m", "backslip_extension_m", "backslip_contraction_m",
          "lost_elongation_m", "peak_pressure_pa", "duration_s")
#: per-design outputs. ``fail_code``: the reason the run went unstable (:data:`FAIL_REASONS`),
#: at ``fail_time_s`` with the offending value; ``fault_phase``: the gait phase that timed
#: out (1..4, 0 none) with the pressure and elongation then; observed extremes for validity.
#: L0/L1 evaluate their cycles quasi-statically after one closed-loop cycle that sets their
#: clock (``period_s``), as the runner does: the observed extremes of that cycle are
#: ``max_pressure_pa``..., those of the per-cycle evaluation ``cycle_max_pressure_pa``...
STATUS = ("cycles_done", "stable", "fail_code", "fail_time_s", "fail_value", "fault_phase",
          "fault_pressure_pa", "fault_elongation_m", "sim_time_s", "final_elongation_m",
          "max_pressure_pa", "min_pressure_pa", "max_elongation_m", "rejected_steps", "tier",
          "period_s", "cycle_max_pressure_pa", "cycle_min_pressure_pa", "cycle_max_elongation_m")
FAIL_REASONS = ("", "accuracy guard", "not finite", "below vacuum", "beyond the pump's reach",
                "velocity", "collapsed", "too long", "no equilibrium", "no equilibrium sliding")
#: tier codes (``tier`` of :data:`STATUS`)
TIERS = ("L0", "L1", "L2")

_C = {name: i for i, name in enumerate(COLUMNS)}
(C_REST, C_MF, C_MR, C_G, C_TARGET, C_VENT, C_SETTLE_RATE, C_SETTLE_TIME, C_DUTY, C_TO_INF,
 C_TO_ELO, C_TO_DEF, C_TO_CON, C_COUNT, C_COMPL, C_AREA, C_DAMP) = range(17)
(C_CELL, C_GAP, C_INMAX, C_CS2, C_CS1) = (_C["cellular.present"], _C["cellular.gap_m"],
                                         _C["cellular.input_max_m"],
                                         _C["cellular.cs2_output_at_max_m"],
                                         _C["cellular.cs1_lift_low_at_max_m"])
C_PNEU = _C["pneumatics.model"]
(C_IDEAL_P, C_IDEAL_TAU, C_Q0, C_STALL, C_V0, C_ORIF_D, C_CD, C_LEAK, C_PA,
 C_RHO) = range(C_PNEU + 1, C_PNEU + 11)
C_FRIC = _C["friction.model"]
(C_MU_SP, C_MU_KP, C_MU_SC, C_MU_KC, C_PAY_F, C_PAY_R, C_ANGLE) = range(C_FRIC + 1, C_FRIC + 8)

# state vector of one design
# (FS, RS: an end at rest, L2; FSLIP, RSLIP: an end sliding, L0/L1)
(T, P, XF, XR, VF, VR, FORCE, FA, RA, FS, RS, HNEXT, CSDIR, STABLE, FAIL, FAIL_T, FAIL_V,
 REJECTED, FSLIP, RSLIP) = range(20)
N_STATE = 20
# derived parameters of one design (what the reference's constructors compute)
(D_REST, D_MF, D_MR, D_NF, D_NR, D_ALF, D_ALR, D_K, D_C, D_CC, D_PSCALE, D_LSCALE, D_PNEU,
 D_IDEAL_P, D_TAU, D_Q0, D_STALL, D_V0, D_AREA, D_PA, D_ORIF, D_LEAK, D_PUMP_LIMIT, D_ATM,
 D_IDEAL_FR, D_SPAD, D_KPAD, D_SCAS, D_KCAS, D_CELL, D_INMAX, D_CS2G, D_CS1G, D_GAP) = range(34)
N_DERIVED = 34

VENT = 1
IDLE, INFLATING, ELONGATED, DEFLATING, CONTRACTED = 0, 1, 2, 3, 4
DEG_TO_RAD = math.pi / 180.0      # as CPython's math.radians

#: compiled once per machine, cached on disk; no GIL held (Dask worker threads run in
#: parallel); divisions follow IEEE (no Python zero-division
#: check: no divisor of the model can be zero for a validated scene, and the check costs time)
_jit = njit(cache=True, nogil=True, error_model="numpy")
#: the step's helpers are inlined in numba's IR (the caller's array accesses and arithmetic
#: then optimise together: 1.4x faster than LLVM's own inlining of separate functions)
_inline = njit(cache=True, nogil=True, error_model="numpy", inline="always")
#: the steppers, which allocate nothing, compiled without numba's reference counting: they only
#: borrow the caller's arrays, and the counting (an atomic NRT_incref/decref pair around each
#: inlined helper that takes an array, inside the sub-step loop) cost a third of the run
_borrowing = njit(cache=True, nogil=True, error_model="numpy", _nrt=False)


@_inline
def _max(a, b):
    """Python's two-argument max (the first of equals, NaN kept if first)."""
    return b if b > a else a


@_inline
def _min(a, b):
    return b if b < a else a


@_inline
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@_jit
def derive(row):
    """Derived parameters of one design from its :data:`COLUMNS` row (the plant's numbers)."""
    d = np.zeros(N_DERIVED)
    angle = row[C_ANGLE] * DEG_TO_RAD
    g = row[C_G]
    m_f = row[C_MF] + row[C_PAY_F]
    m_r = row[C_MR] + row[C_PAY_R]
    cos_a, sin_a = math.cos(angle), math.sin(angle)
    d[D_REST] = row[C_REST]
    d[D_MF], d[D_MR] = m_f, m_r
    d[D_NF], d[D_NR] = m_f * g * cos_a, m_r * g * cos_a
    d[D_ALF], d[D_ALR] = -m_f * g * sin_a, -m_r * g * sin_a
    d[D_CC] = row[C_COUNT] * row[C_COMPL]
    d[D_K] = row[C_AREA] / d[D_CC]
    d[D_C] = row[C_DAMP]
    d[D_PSCALE] = row[C_TARGET]
    d[D_LSCALE] = d[D_CC] * row[C_TARGET]
    d[D_PNEU] = row[C_PNEU]
    d[D_IDEAL_P], d[D_TAU], d[D_Q0] = row[C_IDEAL_P], row[C_IDEAL_TAU], row[C_Q0]
    d[D_STALL], d[D_V0], d[D_AREA], d[D_PA] = row[C_STALL], row[C_V0], row[C_AREA], row[C_PA]
    area = math.pi * 0.25 * row[C_ORIF_D] ** 2
    d[D_ORIF] = row[C_CD] * area * math.sqrt(2.0 / row[C_RHO])
    d[D_LEAK] = row[C_LEAK]
    if row[C_PNEU] == 0.0:
        d[D_PUMP_LIMIT], d[D_ATM] = row[C_TARGET], STANDARD_ATMOSPHERE_PA
    else:
        d[D_PUMP_LIMIT] = row[C_IDEAL_P] if row[C_PNEU] == 1.0 else row[C_STALL]
        d[D_ATM] = row[C_PA]
    d[D_IDEAL_FR] = 1.0 if row[C_FRIC] != 2.0 else 0.0
    d[D_SPAD], d[D_KPAD] = row[C_MU_SP], row[C_MU_KP]
    d[D_SCAS], d[D_KCAS] = row[C_MU_SC], row[C_MU_KC]
    d[D_CELL] = row[C_CELL]
    d[D_INMAX] = row[C_INMAX]
    d[D_CS2G] = row[C_CS2] / row[C_INMAX]
    d[D_CS1G] = row[C_CS1] / row[C_INMAX]
    d[D_GAP] = row[C_GAP]
    return d


# -- pneumatics (worm_sim.effects.pneumatics) --------------------------------------------------
@_inline
def _solve(compliance, b, a, c0):
    quad = compliance + b
    s = 2.0 * abs(c0) / (a + math.sqrt(a * a + 4.0 * quad * abs(c0))) if c0 else 0.0
    return s * s if c0 >= 0.0 else -s * s


@_inline
def _dynamic_step(d, p, h, pump, vent, compliance, volume_rate):
    pa = d[D_PA]
    a = h * pa * d[D_ORIF] if vent else 0.0
    c0 = compliance * p + h * (pa * pump - (p + pa) * volume_rate)
    p1 = _solve(compliance, h * pa * (pump / d[D_STALL] + d[D_LEAK]), a, c0)
    if p1 > d[D_STALL] and pump > 0.0:
        p1 = _solve(compliance, h * pa * d[D_LEAK], a, c0 - h * pa * pump)
    return _max(p1, -pa)


@_inline
def _ideal_step(d, p, h, duty, valve):
    if valve == VENT:
        target = 0.0
    elif duty > 0.0:
        target = d[D_IDEAL_P]
    else:
        return p
    if d[D_TAU] == 0.0:
        return target
    return target + (p - target) * math.exp(-h / d[D_TAU])


@_inline
def _pneu_step(d, p, h, duty, valve, volume, volume_rate):
    """``Pneumatics.step`` with no pressure-dependent volume (``dvolume_dp`` = 0)."""
    if d[D_PNEU] == 1.0:
        return _ideal_step(d, p, h, duty, valve)
    return _dynamic_step(d, p, h, d[D_Q0] * duty, valve == VENT, volume + (p + d[D_PA]) * 0.0,
                         volume_rate)


@_inline
def _rate(d, p, duty, valve, volume, volume_rate):
    pa = d[D_PA]
    pump = d[D_Q0] * duty * (1.0 - p / d[D_STALL]) if p < d[D_STALL] else 0.0
    vent = d[D_ORIF] * math.copysign(math.sqrt(abs(p)), p) if valve == VENT else 0.0
    return (pa * (pump - vent - d[D_LEAK] * p) - (p + pa) * volume_rate) / volume


@_inline
def _time_constant(d, p, duty, valve, volume, p_floor):
    slope = d[D_Q0] * duty / d[D_STALL] + d[D_LEAK]
    if valve == VENT:
        slope += 0.5 * d[D_ORIF] / math.sqrt(_max(abs(p), p_floor))
    return volume / (d[D_PA] * slope) if slope > 0.0 else math.inf


# -- shared by the tiers (worm_sim.tiers.base) -------------------------------------------------
@_inline
def _note_command(s, duty, valve):
    if valve == VENT:
        s[CSDIR] = -1.0
    elif duty > 0.0:
        s[CSDIR] = 1.0


@_inline
def _anchors(s, d):
    """(front pad engaged, rear pad engaged) as 1.0/0.0, from the CS direction."""
    direction = s[CSDIR]
    if d[D_CELL] == 1.0:
        u = d[D_INMAX] * direction
        return (1.0 if d[D_CS1G] * u <= 0.0 else 0.0), (1.0 if d[D_CS2G] * u >= d[D_GAP] else 0.0)
    return (1.0 if direction <= 0.0 else 0.0), (1.0 if direction > 0.0 else 0.0)


@_inline
def _limits(d, front, rear):
    """(static, kinetic) friction limits [N] of the front then the rear."""
    if d[D_IDEAL_FR] == 1.0:
        hold_f = IDEAL_HOLD_N if front == 1.0 else 0.0
        hold_r = IDEAL_HOLD_N if rear == 1.0 else 0.0
        return hold_f, hold_f, hold_r, hold_r
    return ((d[D_SPAD] if front == 1.0 else d[D_SCAS]) * d[D_NF],
            (d[D_KPAD] if front == 1.0 else d[D_KCAS]) * d[D_NF],
            (d[D_SPAD] if rear == 1.0 else d[D_SCAS]) * d[D_NR],
            (d[D_KPAD] if rear == 1.0 else d[D_KCAS]) * d[D_NR])


@_inline
def _chamber_volume(d, xf, xr):
    """``Pneumatics.volume`` with the ends at ``xf``, ``xr`` [m]: (m3, dV/de m2), floored at
    a tenth of the rest volume."""
    v = d[D_V0] + d[D_AREA] * (xf - xr - d[D_REST])
    floor = 0.1 * d[D_V0]
    if v > floor:
        return v, d[D_AREA]
    return floor, 0.0


@_inline
def _supply_step(d, p, h, duty, valve, volume, dvdp, volume_rate):
    """The chamber's step from ``p`` [Pa] (``Pneumatics.step``), or the ideal supply without
    pneumatics."""
    if d[D_PNEU] == 0.0:
        if valve == VENT:
            return 0.0
        return d[D_PSCALE] if duty > 0.0 else p
    if d[D_PNEU] == 1.0:
        return _ideal_step(d, p, h, duty, valve)
    return _dynamic_step(d, p, h, d[D_Q0] * duty, valve == VENT,
                         volume + (p + d[D_PA]) * dvdp, volume_rate)


# -- L2 (worm_sim.tiers.dynamic, worm_sim.tiers.base) ------------------------------------------
@_inline
def _fail(s, code, value):
    if s[STABLE] == 1.0:
        s[STABLE], s[FAIL], s[FAIL_T], s[FAIL_V] = 0.0, code, s[T], value
    return False


@_inline
def _check(s, d):
    p, xf, xr = s[P], s[XF], s[XR]
    for v in (p, xf, xr, s[VF], s[VR], s[FORCE]):
        if not math.isfinite(v):
            return _fail(s, 2.0, 0.0)
    if p < -d[D_ATM]:
        return _fail(s, 3.0, p)
    if p > d[D_PUMP_LIMIT] * (1.0 + PRESSURE_TOLERANCE):
        return _fail(s, 4.0, p)
    if _max(abs(s[VF]), abs(s[VR])) > VELOCITY_BOUND_M_S:
        return _fail(s, 5.0, 0.0)
    length = xf - xr
    if length <= 0.0:
        return _fail(s, 6.0, length)
    if length > BODY_LENGTH_FACTOR * d[D_REST]:
        return _fail(s, 7.0, length)
    return True


@_inline
def _pressure_step_cap(d, p, h_next, u, duty, valve, volume, dv_de):
    """``DynamicTier._pressure_step_cap`` at pressure ``p``, proposed step ``h_next`` and
    elongation rate ``u``."""
    tau = _time_constant(d, p, duty, valve, volume, 1e-2 * d[D_PSCALE])
    if tau >= h_next:
        return tau
    rate = _rate(d, p, duty, valve, volume, dv_de * u)
    if tau * abs(rate) <= PRESSURE_RTOL * _max(abs(p), d[D_PSCALE]):
        return math.inf
    return tau


@_inline
def _trial(d, h, duty, valve, front, rear, sf, kf, sr, kr, guarded, volume, dv_de, xf, xr, vf,
           vr, p0, front_stuck, rear_stuck, front_anchor, rear_anchor):
    """``DynamicTier._trial`` from the state passed as scalars (the ends ``xf``, ``xr`` [m],
    their velocities, the pressure ``p0``, which ends stick and touch): (error, vf1, vr1, p1,
    force)."""
    k, c = d[D_K], d[D_C]
    e = xf - xr - d[D_REST]
    u0 = vf - vr
    if guarded:
        beta = (p0 + d[D_PA]) * dv_de / volume
        p_pred = _pneu_step(d, p0, h, duty, valve, volume, dv_de * u0) + beta * h * u0
    else:
        beta = 0.0
        p_pred = _supply_step(d, p0, h, duty, valve, 0.0, 0.0, 0.0)
    cap_f = sf if front_stuck == 1.0 or front != front_anchor else kf
    cap_r = sr if rear_stuck == 1.0 or rear != rear_anchor else kr
    f_star = k * (d[D_CC] * p_pred - e)
    stiff = h * k * (1.0 + d[D_CC] * beta) + c
    af, ar = d[D_MF] / h, d[D_MR] / h
    bf = af * vf + f_star + d[D_ALF]
    br = ar * vr - f_star + d[D_ALR]
    vf1 = vr1 = 0.0
    if abs(bf) <= cap_f and abs(br) <= cap_r:
        pass
    else:
        vf_slide = (bf - kf * _sign(bf)) / (af + stiff)
        vr_slide = (br - kr * _sign(br)) / (ar + stiff)
        if abs(bf) > cap_f and abs(br + stiff * vf_slide) <= cap_r:
            vf1 = vf_slide
        elif abs(br) > cap_r and abs(bf + stiff * vr_slide) <= cap_f:
            vr1 = vr_slide
        else:
            rhs_f = bf - kf * _sign(bf + stiff * vr_slide)
            rhs_r = br - kr * _sign(br + stiff * vf_slide)
            det = af * ar + stiff * (af + ar)
            vf1 = ((ar + stiff) * rhs_f + stiff * rhs_r) / det
            vr1 = (stiff * rhs_f + (af + stiff) * rhs_r) / det
    u1 = vf1 - vr1
    p_linear = p_pred - beta * h * u1
    force = f_star - stiff * u1
    if not guarded:
        return 0.0, vf1, vr1, p_linear, force
    rate = dv_de * u1
    pump, vent = d[D_Q0] * duty, valve == VENT
    half = 0.5 * h
    p_mid = _dynamic_step(d, p0, half, pump, vent, volume, rate)
    volume_mid = _max(volume + half * rate, 0.1 * d[D_V0])
    p1 = _dynamic_step(d, p0, h, pump, vent, volume, rate)
    p_two = _dynamic_step(d, p_mid, half, pump, vent, volume_mid, rate)
    if not (math.isfinite(p_linear) and p_linear >= -d[D_PA]):
        return math.inf, vf1, vr1, p1, force
    gap = _max(abs(p_linear - p1), abs(p_two - p1))
    slip = 0.5 * h * _max(abs(vf1 - vf), abs(vr1 - vr))
    return (_max(gap / (PRESSURE_RTOL * _max(abs(p1), d[D_PSCALE])),
                 slip / (POSITION_RTOL * d[D_LSCALE])), vf1, vr1, p1, force)


@_borrowing
def _advance(s, d, h, duty, valve):
    """``DynamicTier.advance``: ``h`` [s] in accepted sub-steps, then the health check. The
    state is held in local scalars while it steps (the compiler keeps them in registers and
    reuses what the parameters give; through the array it could not), written back at the end."""
    _note_command(s, duty, valve)
    front, rear = _anchors(s, d)
    sf, kf, sr, kr = _limits(d, front, rear)
    guarded = d[D_PNEU] == 2.0
    t, p, xf, xr, vf, vr, force = s[T], s[P], s[XF], s[XR], s[VF], s[VR], s[FORCE]
    fa, ra, fs, rs, h_next, rejected = s[FA], s[RA], s[FS], s[RS], s[HNEXT], s[REJECTED]
    t_end = t + h
    failed = False
    while t < t_end:
        proposal = h_next
        remaining = t_end - t
        if proposal < remaining:
            dt = remaining / math.ceil(remaining / proposal - 1e-9)
        else:
            dt = remaining
        volume = dv_de = 0.0
        if guarded:
            volume, dv_de = _chamber_volume(d, xf, xr)
            dt = _min(dt, _pressure_step_cap(d, p, h_next, vf - vr, duty, valve, volume, dv_de))
        last = remaining - dt < 1e-9 * h
        if last:
            dt = remaining
        err, vf1, vr1, p1, force1 = _trial(d, dt, duty, valve, front, rear, sf, kf, sr, kr,
                                           guarded, volume, dv_de, xf, xr, vf, vr, p, fs, rs,
                                           fa, ra)
        if err <= 1.0:
            vf, vr = vf1, vr1
            xf += dt * vf1
            xr += dt * vr1
            p, force = p1, force1
            fa, ra = front, rear
            fs = 1.0 if vf1 == 0.0 else 0.0
            rs = 1.0 if vr1 == 0.0 else 0.0
            t += dt
            if last:
                t = t_end
            factor = GROW if err == 0.0 else _min(GROW, 0.9 / math.sqrt(err))
            h_next = _max(_max(dt * factor, proposal if factor >= 1.0 else 0.0), MIN_STEP_S)
            continue
        rejected += 1.0
        if dt <= MIN_STEP_S:
            failed = True
            break
        if not math.isfinite(err):
            factor = SHRINK
        else:
            factor = _max(SHRINK, _min(0.5, 0.9 / math.sqrt(err)))
        h_next = _max(dt * factor, MIN_STEP_S)
    s[T], s[P], s[XF], s[XR], s[VF], s[VR], s[FORCE] = t, p, xf, xr, vf, vr, force
    s[FA], s[RA], s[FS], s[RS], s[HNEXT], s[REJECTED] = fa, ra, fs, rs, h_next, rejected
    if failed:
        _fail(s, 1.0, 0.0)
        return
    _check(s, d)


# -- L0, L1 (worm_sim.tiers.quasistatic) -------------------------------------------------------
@_borrowing
def _settle(s, d):
    """``QuasiStaticTier.settle``: the ends to force balance at the pressure ``s[P]``."""
    k = d[D_K]
    e = s[XF] - s[XR] - d[D_REST]
    e_free = d[D_CC] * s[P]
    trial = k * (e_free - e)
    front, rear = _anchors(s, d)
    sf, kf, sr, kr = _limits(d, front, rear)
    gf, gr = d[D_ALF], d[D_ALR]
    cap_f = kf if s[FSLIP] == 1.0 and front == s[FA] else sf
    cap_r = kr if s[RSLIP] == 1.0 and rear == s[RA] else sr
    hi_f, lo_f = cap_f - gf, -cap_f - gf
    hi_r, lo_r = gr + cap_r, gr - cap_r
    s[FA], s[RA] = front, rear
    if _max(lo_f, lo_r) > _min(hi_f, hi_r):
        _fail(s, 8.0, 0.0)
        return
    if trial > _min(hi_f, hi_r):
        yield_f, yield_r = hi_f <= hi_r + TIE_N, hi_r <= hi_f + TIE_N
        level = _min(kf - gf if yield_f else hi_f, gr + kr if yield_r else hi_r)
    elif trial < _max(lo_f, lo_r):
        yield_f, yield_r = lo_f >= lo_r - TIE_N, lo_r >= lo_f - TIE_N
        level = _max(-kf - gf if yield_f else lo_f, gr - kr if yield_r else lo_r)
    else:
        s[FSLIP] = s[RSLIP] = 0.0
        s[FORCE] = trial
        return
    if level < _max(lo_f, lo_r) - TIE_N or level > _min(hi_f, hi_r) + TIE_N:
        _fail(s, 9.0, 0.0)
        return
    de = (e_free - level / k) - e
    share = 0.5 if (yield_f and yield_r) else 1.0
    if yield_f:
        s[XF] += share * de
    if yield_r:
        s[XR] -= share * de
    s[FSLIP] = 1.0 if yield_f else 0.0
    s[RSLIP] = 1.0 if yield_r else 0.0
    s[FORCE] = level


@_borrowing
def _advance_quasi_static(s, d, h, duty, valve, saved):
    """``QuasiStaticTier.advance``: the pressure step, then force balance (redone once with
    the other chamber compliance if the sliding state changed)."""
    volume = dv_de = 0.0
    if d[D_PNEU] != 0.0:
        volume, dv_de = _chamber_volume(d, s[XF], s[XR])
    grow = dv_de * d[D_CC]
    for j, index in enumerate((P, XF, XR, FORCE, FA, RA, FSLIP, RSLIP, CSDIR)):
        saved[j] = s[index]
    _note_command(s, duty, valve)
    sliding = s[FSLIP] == 1.0 or s[RSLIP] == 1.0
    s[P] = _supply_step(d, s[P], h, duty, valve, volume, grow if sliding else 0.0, 0.0)
    _settle(s, d)
    if (s[FSLIP] == 1.0 or s[RSLIP] == 1.0) != sliding:
        for j, index in enumerate((P, XF, XR, FORCE, FA, RA, FSLIP, RSLIP, CSDIR)):
            s[index] = saved[j]
        _note_command(s, duty, valve)
        s[P] = _supply_step(d, s[P], h, duty, valve, volume, 0.0 if sliding else grow, 0.0)
        _settle(s, d)
    s[T] += h
    s[VF], s[VR] = (s[XF] - saved[1]) / h, (s[XR] - saved[2]) / h
    _check(s, d)


@_borrowing
def _cycle(s, d, tier, peak_pa, increments, out):
    """``KinematicTier.cycle`` (L0, closed form) or ``QuasiStaticTier.cycle`` (L1): one cycle
    0 -> ``peak_pa`` -> 0; fills ``out`` = (displacement, elongation, back-slips) [m]."""
    if tier == 0:
        e = d[D_CC] * peak_pa
        s[XF] += e
        s[XR] += e
        out[0], out[1], out[2], out[3] = e, e, 0.0, 0.0
        return
    xf0 = s[XF]
    peak_e = s[XF] - s[XR] - d[D_REST]
    back_ext = back_con = 0.0
    for i in range(1, 2 * increments + 1):
        frac = i / increments if i <= increments else (2 * increments - i) / increments
        xf, xr = s[XF], s[XR]
        if i <= increments:
            _note_command(s, 1.0, 0)
        else:
            _note_command(s, 0.0, VENT)
        s[P] = peak_pa * frac
        _settle(s, d)
        if i <= increments:
            back_ext += _max(0.0, xr - s[XR])
            peak_e = _max(peak_e, s[XF] - s[XR] - d[D_REST])
        else:
            back_con += _max(0.0, xf - s[XF])
    s[FSLIP] = s[RSLIP] = 0.0
    _check(s, d)
    out[0], out[1], out[2], out[3] = s[XF] - xf0, peak_e, back_ext, back_con


# -- the gait and the run (worm_sim.gait, worm_sim.twin, worm_sim.runner) -----------------------
@_jit
def _new_state(d):
    """A tier at rest (``Tier.__init__``, ``DynamicTier.__init__``)."""
    s = np.zeros(N_STATE)
    s[XF] = d[D_REST]
    s[FA], s[FS], s[RS], s[STABLE] = 1.0, 1.0, 1.0, 1.0
    s[HNEXT] = math.inf
    return s


@_jit
def _closed_loop(row, d, s, tier, cycles, control_dt_s, max_step_s, records, observed):
    """``runner._closed_loop``: the gait in closed loop on the twin ``s`` of ``tier``; fills
    ``records`` and ``observed`` (the validity monitor's extremes: max p, min p, max e);
    returns (cycles completed, phase that timed out or 0, its pressure, its elongation)."""
    saved = np.zeros(9)
    timeouts = (0.0, row[C_TO_INF], row[C_TO_ELO], row[C_TO_DEF], row[C_TO_CON])
    target, vent_p, duty_in = row[C_TARGET], row[C_VENT], row[C_DUTY]
    settle_rate, settle_time = row[C_SETTLE_RATE], row[C_SETTLE_TIME]
    completed = 0
    last_front, last_rear = s[XF], s[XR]
    cycle_t0, cycle_front0 = s[T], s[XF]
    peak_p, peak_e = 0.0, -math.inf
    b_ext = b_con = 0.0
    phase, phase_t0 = INFLATING, s[T]
    has_last, last_t, last_e, has_calm, calm_since = False, 0.0, 0.0, False, 0.0
    n_sub = max(1, math.ceil(control_dt_s / max_step_s - 1e-9))
    h = control_dt_s / n_sub
    while True:
        if phase == INFLATING:
            duty, valve = 1.0 * duty_in, 0
        elif phase == ELONGATED:
            duty, valve = 0.0 * duty_in, 0
        else:
            duty, valve = 0.0 * duty_in, VENT
        for _ in range(n_sub):                          # Twin.step
            if tier == 2:
                _advance(s, d, h, duty, valve)
            else:
                _advance_quasi_static(s, d, h, duty, valve, saved)
            if s[STABLE] == 0.0:
                break
        p = s[P]
        e = (s[XF] - s[XR]) - d[D_REST]
        observed[0], observed[1] = _max(observed[0], p), _min(observed[1], p)
        observed[2] = _max(observed[2], e)
        if s[STABLE] == 0.0:
            return completed, 0, 0.0, 0.0
        t, front, rear = s[T], s[XF], s[XR]
        # GaitSequencer.update
        if phase == INFLATING or phase == ELONGATED:
            b_ext += _max(0.0, last_rear - rear)
        else:
            b_con += _max(0.0, last_front - front)
        last_front, last_rear = front, rear
        peak_p = _max(peak_p, p)
        peak_e = _max(peak_e, e)
        if t - phase_t0 > timeouts[phase]:
            return completed, phase, p, e
        settled = False
        if phase == ELONGATED or phase == CONTRACTED:   # GaitSequencer._settled
            prev, prev_t, prev_e = has_last, last_t, last_e
            has_last, last_t, last_e = True, t, e
            if prev and t > prev_t:
                if abs(e - prev_e) / (t - prev_t) >= settle_rate:
                    has_calm = False
                else:
                    if not has_calm:
                        has_calm, calm_since = True, prev_t
                    settled = t - calm_since >= settle_time
        new_phase = phase
        if phase == INFLATING:
            if p >= target:
                new_phase = ELONGATED
        elif phase == ELONGATED:
            if settled:
                new_phase = DEFLATING
        elif phase == DEFLATING:
            if p <= vent_p:
                new_phase = CONTRACTED
        elif settled:
            rec = records[completed]
            rec[0], rec[1], rec[2], rec[3] = front - cycle_front0, peak_e, b_ext, b_con
            rec[4], rec[5], rec[6] = d[D_CC] * peak_p - peak_e, peak_p, t - cycle_t0
            completed += 1
            if completed >= cycles:
                return completed, 0, 0.0, 0.0
            cycle_t0, cycle_front0 = t, front
            peak_p, peak_e = 0.0, -math.inf
            b_ext = b_con = 0.0
            new_phase = INFLATING
        if new_phase != phase:                          # GaitSequencer._enter
            phase, phase_t0 = new_phase, t
            has_last, has_calm = False, False


@_jit
def run_design(row, tier, cycles, control_dt_s, max_step_s, increments, records, status):
    """Run one design (``row`` of :data:`COLUMNS`) on ``tier`` (0 L0, 1 L1, 2 L2) for
    ``cycles`` gait cycles at the control period ``control_dt_s`` [s] and internal step bound
    ``max_step_s`` [s], as ``runner.run`` does (L0/L1: quasi-static cycles in ``increments``
    pressure steps per ramp, after one closed-loop cycle for the period); fills ``records``
    (cycles x :data:`RECORD`) and ``status`` (:data:`STATUS`)."""
    d = derive(row)
    if tier == 0:
        d[D_IDEAL_FR] = 1.0                             # L0: ideal anchoring
    observed = np.array([-math.inf, math.inf, -math.inf])
    cycle_observed = np.array([-math.inf, math.inf, -math.inf])
    if tier == 2:
        s = _new_state(d)
        completed, fault, fault_p, fault_e = _closed_loop(
            row, d, s, tier, cycles, control_dt_s, max_step_s, records, observed)
        period, sim_time = 0.0, s[T]
    else:
        clock = _new_state(d)
        first = np.zeros((1, records.shape[1]))
        done, fault, fault_p, fault_e = _closed_loop(
            row, d, clock, tier, 1, control_dt_s, max_step_s, first, observed)
        period = first[0, 6] if done else 0.0
        s = _new_state(d)
        completed = 0
        out = np.zeros(4)
        if fault == 0:
            peak = row[C_TARGET]
            free = d[D_CC] * peak
            for n in range(cycles):
                _cycle(s, d, tier, peak, increments, out)
                cycle_observed[0] = _max(cycle_observed[0], peak)
                cycle_observed[1] = _min(cycle_observed[1], peak)
                cycle_observed[2] = _max(cycle_observed[2], out[1])
                rec = records[n]
                rec[0], rec[1], rec[2], rec[3] = out[0], out[1], out[2], out[3]
                rec[4], rec[5], rec[6] = free - out[1], peak, period
                completed += 1
                if s[STABLE] == 0.0:
                    break
        sim_time = period * completed
    status[0], status[1], status[2] = completed, s[STABLE], s[FAIL]
    status[3], status[4], status[5] = s[FAIL_T], s[FAIL_V], fault
    status[6], status[7], status[8] = fault_p, fault_e, sim_time
    status[9] = (s[XF] - s[XR]) - d[D_REST]
    status[10], status[11], status[12], status[13] = observed[0], observed[1], observed[2], s[REJECTED]
    status[14], status[15] = tier, period
    status[16], status[17], status[18] = cycle_observed[0], cycle_observed[1], cycle_observed[2]


@njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def run_designs(rows, tier, cycles, control_dt_s, max_step_s, increments, records, status):
    """:func:`run_design` for every row of ``rows`` (n x :data:`COLUMNS`), in parallel threads;
    ``records`` is n x cycles x :data:`RECORD`, ``status`` n x :data:`STATUS`."""
    for i in prange(rows.shape[0]):
        run_design(rows[i], tier, cycles, control_dt_s, max_step_s, increments, records[i],
                   status[i])


@_jit
def run_designs_serial(rows, tier, cycles, control_dt_s, max_step_s, increments, records, status):
    """:func:`run_designs` in the calling thread only (one core; safe in any worker thread)."""
    for i in range(rows.shape[0]):
        run_design(rows[i], tier, cycles, control_dt_s, max_step_s, increments, records[i],
                   status[i])
