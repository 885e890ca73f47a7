"""Torsional dynamics of the planetary stage with its drive line (PHYSICS.md section 4).

Bodies and physical angles (all counter-clockwise positive, ring fixed):

    theta_m  motor / drive inertia J_m, joined to the sun by the input shaft K_in
    theta_s  sun I_s
    theta_c  carrier I_c plus the planets' orbital inertia N m_p r_c^2
    q_n      planet n's rotation relative to the carrier, counted in the sense opposite to
             the sun (so q_n > 0 in forward running); planet n's absolute rotation is
             theta_c - q_n
    theta_L  load inertia J_L, joined to the carrier by the output shaft K_out

Lagrangian (one for all equations, PHYSICS.md erratum of eq. 2.4x):

    T = 1/2 J_m w_m^2 + 1/2 I_s w_s^2 + 1/2 (I_c + N m_p r_c^2) w_c^2
        + sum_n 1/2 I_p (w_c - dq_n/dt)^2 + 1/2 J_L w_L^2
    V = sum_n [1/2 k_sn f(d_sn)^2 + 1/2 k_rn f(d_rn)^2] + 1/2 K_in (theta_m - theta_s)^2
        + 1/2 K_out (theta_c - theta_L)^2
    d_sn = r_bs (theta_s - theta_c) - r_bp q_n,    d_rn = r_bp q_n - r_br theta_c   (eq. 2.54-2.59)

The planet term (w_c - dq_n/dt) gives the frame coupling I_p theta_c'' in the planet equation
and N I_p in the carrier inertia that the thesis's free-body equations miss. The mesh
stiffness k(t) is evaluated along the motion (thesis convention, no dk/dtheta force), so the
mesh springs exchange energy with the drive at the rate 1/2 (dk/dt) f(d)^2; with a constant
stiffness the model is conservative (both checked in tests/test_gearbox.py).

Coordinates integrated (deviations from the rigid-body rotation, PHYSICS.md section 4):

    q = [theta_L, e_out, u_s, e_in, u_1 .. u_N]
    theta_c = theta_L + e_out,   theta_s = i theta_c + u_s / r_bs,   theta_m = theta_s + e_in,
    q_n = (z_r / z_p) theta_c + u_n / r_bp

so that the mesh deflections are simply d_sn = u_s - u_n and d_rn = u_n, and the shaft twists
are e_in and e_out: every coordinate but theta_L is small, and theta_L (the rigid mode) is
wrapped modulo 2 pi z_s / z_r, the period after which every mesh, the cracked tooth included,
repeats. The mass matrix in q is constant, M_q = A^T M_phys A, inverted once.

Mesh force per mesh: F = k f(d, B) + c d' while in contact (|d| > B), 0 in the backlash dead
zone (eq. 2.40; B is half the normal backlash), shared between the pairs in contact in
proportion to their stiffness. Damping c = 2 zeta sqrt(k m_eq) with equivalent masses
I / r_b^2 (PHYSICS.md erratum of eq. 2.38-2.39). Sliding friction per pair: mu F_j sign(v_s)
with arms rho_1, rho_2 (thesis eq. 3.2-3.3, 3.18-3.23; sign smoothed by tanh(v_s / v_0)),
dissipative by construction. Windage and tare act on the sun (thesis ch. 3.2).

Integrator: classical RK4 at a fixed step chosen from the highest natural frequency of the
linearised system (maximum mesh stiffness): omega_max dt <= ``OMEGA_DT`` = 1, where RK4's
relative frequency error on the top mode is (omega dt)^4 / 120 = 0.8 % and far smaller in the
measured band, and from the output band (``in_band_omega_dt``). A step in which any mesh
changes contact state (enters or leaves the backlash dead zone) is redone with 16 sub-steps.
Outputs are averaged over blocks of steps (trapezoidal, ``decimation`` blocks per output
sample; the run starts half a block early so that each sample is centred on its time
stamp) and then decimated to
the output rate with scipy's zero-phase FIR filter (20 x the decimation factor + 1 taps,
``fir_decimate``), with the block averages' droop equalised (``block_decimation_filter``).

Quasi-static model (``GearboxModel(fidelity='quasi_static')``, the actuator's default): the
sun's and planets' local deviations are algebraic (their local inertia dropped, their
rigid-body inertial loads kept; ``_local_solve_qs``), which removes the local modes (27-53 kHz
for the ``ema`` preset, far above the measured band) and keeps the load and input-shaft modes;
the step is then set by the input-shaft mode (``QS_OMEGA_DT``) and the output band.
Validated against the full model in tests/test_gearbox_quasi_static.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numba
import numpy as np
from numba import literally

from simulator.geometry import planet_ring_mesh, sun_planet_mesh
from simulator.params import GearboxParameters
from simulator.stiffness import StiffnessTables, build_stiffness_tables

__all__ = [
    "GearboxCase",
    "GearboxResult",
    "GearboxModel",
    "simulate_gearbox",
    "simulate_gearbox_batch",
    "CHANNELS",
    "n_channels",
]

# ---- scalar parameter layout (indices into the float64 parameter vector) --------------------
P_RATIO, P_ZS, P_ZR, P_ZP, P_RBS, P_RBP, P_M, P_GAMMA, P_B = range(9)
P_CS, P_CR, P_KIN, P_CIN, P_KOUT, P_COUT, P_TIN, P_TLOAD = range(9, 17)
P_MU_S, P_MU_R, P_W0, P_WIND, P_TARE, P_PERIOD, P_TIN_AMP, P_TIN_W = range(17, 25)
# derived constants, precomputed so the kernel multiplies instead of dividing
P_INV_RBS, P_INV_RBP, P_ZR_ZP, P_ZS_2PI, P_ZR_2PI, P_INV_ZS, P_INV_W0 = range(25, 32)
# edges (mod one mesh cycle) of the table cells holding a contact start or end: 4 per mesh
P_EDGES_S, P_EDGES_R = 32, 36
# quasi-static model: rigid-body inertial loads of the sun and of a planet per unit carrier
# acceleration on their local coordinates (``_local_solve_qs``)
P_QS_GS, P_QS_GP = 40, 41
N_PARAMS = 42

#: Model kinds of the compiled kernel: every coordinate dynamic, or the sun's and planets'
#: local deviations quasi-static (``_rhs_qs``).
FULL, QUASI_STATIC = 0, 1
# (the stepping functions take the kind as a compile-time literal, ``numba.literally`` in the
# ``*_kind`` drivers, so each model gets its own machine code without the other's branches)

#: Output decimation: blocks at 4 x the output rate, then a zero-phase FIR decimation by 4;
#: 2 for the quasi-static model, whose step may reach half the output period.
DECIMATION = 4
QS_DECIMATION = 2

#: Mesh-table resolution: nodes per mesh cycle (stiffness jumps at contact start and end are
#: resolved to 1/512 of a mesh cycle, far below one solver step).
TABLE_NODES_PER_CYCLE = 512

#: Accuracy criterion of the fixed step: omega_max dt (RK4 relative frequency error
#: (omega dt)^4 / 120 = 0.8 % on the top mode, 1e-4 at a third of it; convergence checked
#: by halving the step in tests/test_gearbox.py).
OMEGA_DT = 1.0

#: The same for the quasi-static model, whose top retained mode (the input-shaft mode, 6.3 kHz
#: for the ``ema`` preset) lies above the recorded band: RK4's frequency error on it is
#: (omega dt)^4 / 120 = 2.4 % and its numerical damping ratio about 2 %, far inside the
#: stability limit 2.83; the in-band output converges (docs/validation.md, "Quasi-static gearbox").
QS_OMEGA_DT = 1.3

#: Output channels (per solver step, then averaged and decimated), with units.
CHANNELS = (
    ["motor_speed_rad_s", "sun_speed_rad_s", "carrier_speed_rad_s", "load_speed_rad_s",
     "output_torque_nm", "input_shaft_torque_nm", "sun_accel_rad_s2", "carrier_accel_rad_s2",
     "input_torque_nm"]
)
_N_FIXED = len(CHANNELS)


@numba.njit(cache=True, fastmath=True)
def _fir_decimate_into(xs, h, factor, cols, start, out):
    """out[i, k] = sum_m h[m] xs[(start + k) factor + m - half, cols[i]] for sample-major xs
    (samples, channels), indices clamped to the record (edge padding); h symmetric (tap pairs
    summed first). The inner loop runs over the channels of one sample (contiguous); fastmath
    lets it vectorise (deterministic on a given machine)."""
    taps = h.shape[0]
    half = (taps - 1) // 2
    n = xs.shape[0]
    n_ch = cols.shape[0]
    acc = np.empty(n_ch)
    for k in range(out.shape[1]):
        centre = (start + k) * factor
        mid = min(centre, n - 1)
        for i in range(n_ch):
            acc[i] = h[half] * xs[mid, cols[i]]
        for m in range(1, half + 1):  # h symmetric: one product per pair of taps
            lo = min(max(centre - m, 0), n - 1)
            hi = min(centre + m, n - 1)
            hm = h[half + m]
            for i in range(n_ch):
                acc[i] += hm * (xs[lo, cols[i]] + xs[hi, cols[i]])
        for i in range(n_ch):
            out[i, k] = acc[i]


def decimation_filter(factor: int) -> np.ndarray:
    """Hamming-windowed sinc low-pass with 20 x factor + 1 taps and its cut-off at the new
    Nyquist frequency (the filter scipy's ``decimate(..., ftype='fir')`` designs)."""
    taps = 20 * factor + 1
    n = np.arange(taps) - (taps - 1) / 2
    h = np.sinc(n / factor) * np.hamming(taps)
    return h / h.sum()


def block_decimation_filter(factor: int, steps_per_block: int) -> np.ndarray:
    """``decimation_filter`` with the droop of the kernels' block averages equalised: the
    trapezoidal average of ``steps_per_block`` steps has the response 1 - (omega sigma)^2 / 2 + ...
    (sigma^2 its time variance); the 3-tap filter [-a, 1 + 2a, -a] at the block rate, with
    a = sigma^2 / (2 T_block^2), cancels that term (one step per block, the quasi-static
    default: 0.4 % droop at a tenth of the block rate instead of 4.9 %)."""
    w = np.full(steps_per_block + 1, 1.0)
    w[0] = w[-1] = 0.5
    w /= w.sum()
    t = np.arange(steps_per_block + 1) / steps_per_block - 0.5  # in block periods
    a = 0.5 * float(np.sum(w * t * t))
    return np.convolve(decimation_filter(factor), [-a, 1.0 + 2.0 * a, -a])


def fir_decimate(x: np.ndarray, factor: int) -> np.ndarray:
    """Zero-phase FIR decimation along the last axis of a 2-D array with ``decimation_filter``,
    evaluated only at the kept samples; the ends are padded with the edge values."""
    return decimate_samples(np.ascontiguousarray(x.T), factor)


def decimate_samples(xs: np.ndarray, factor: int, columns=None, start: int = 0,
                     steps_per_block: int | None = None) -> np.ndarray:
    """``fir_decimate`` of sample-major data xs (samples, channels), the kernels' block layout,
    for the channel indices ``columns`` (default all), output samples from ``start`` on (the
    ones before, e.g. a discarded start-up, are not computed); returns (channels, samples).
    ``steps_per_block``: xs are the kernels' block averages of that many steps, whose droop is
    equalised (``block_decimation_filter``)."""
    cols = np.arange(xs.shape[1]) if columns is None else np.asarray(columns, dtype=np.int64)
    if factor == 1:
        return np.ascontiguousarray(xs[start:, cols].T)
    h = decimation_filter(factor) if steps_per_block is None else block_decimation_filter(factor, steps_per_block)
    out = np.empty((cols.size, max((xs.shape[0] + factor - 1) // factor - start, 0)))
    _fir_decimate_into(xs, h, factor, cols, start, out)
    return out


def _jump_cell_edges(contact_ratio: float) -> np.ndarray:
    """Edges, as fractions of a mesh cycle, of the table cells across which the mesh stiffness
    jumps: a pair enters at the node xi = 0 (cell [-1/M, 0]) and leaves at xi = eps (the cell
    that contains frac(eps))."""
    m = TABLE_NODES_PER_CYCLE
    exit_cell = math.floor((contact_ratio % 1.0) * m) / m
    return np.array([1.0 - 1.0 / m, 0.0, exit_cell, exit_cell + 1.0 / m]) % 1.0


def n_channels(n_planets: int) -> int:
    """Number of output channels for ``n_planets`` planets."""
    return len(CHANNELS) + 9 * n_planets


def _planet_channels(n: int) -> list[str]:
    names = []
    for prefix in ("planet_speed_rel_rad_s", "planet_accel_rad_s2", "sun_planet_force_n",
                   "planet_ring_force_n", "sun_planet_stiffness_n_per_m",
                   "planet_ring_stiffness_n_per_m", "sun_planet_deflection_m",
                   "planet_ring_deflection_m", "truth_cracked_tooth_force_n"):
        names += [f"{prefix}_{k + 1}" for k in range(n)]
    return names


# ---------------------------------------------------------------------------------------------
# compiled kernel
# ---------------------------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _dead_zone(d, b):
    if d > b:
        return d - b
    if d < -b:
        return d + b
    return 0.0


@numba.njit(cache=True, inline="always")
def _smooth_sign(x):
    """sign(x) with a linear ramp on |x| < 1 (regularised Coulomb friction)."""
    if x > 1.0:
        return 1.0
    if x < -1.0:
        return -1.0
    return x


@numba.njit(cache=True)
def _contact_signature(q, p, n_pl):
    """Bit mask of the meshes in contact (|d| > B) at state q."""
    b = p[P_B]
    sig = 0
    for j in range(n_pl):
        if abs(q[2] - q[4 + j]) > b:
            sig |= 1 << (2 * j)
        if abs(q[4 + j]) > b:
            sig |= 1 << (2 * j + 1)
    return sig


@numba.njit(cache=True, inline="always")
def _table_positions(phi, theta_c, psi_j, p):
    """Fractional node indices of planet j's sun-planet mesh (over one sun revolution relative
    to the carrier, from tooth 0's entry) and planet-ring mesh (over one mesh cycle) in the
    mesh tables, for the sun angle relative to the carrier phi and the carrier angle."""
    pos = (phi - psi_j) * p[P_ZS_2PI]
    pos -= p[P_ZS] * math.floor(pos * p[P_INV_ZS])  # [0, z_s) tooth pitches
    pos_r = (theta_c + psi_j) * p[P_ZR_2PI] + p[P_GAMMA]
    return pos * p[P_M], (pos_r - math.floor(pos_r)) * p[P_M]


@numba.njit(cache=True, inline="always")
def _lookup(tab, row, x):
    """Linear interpolation in row ``row`` of a mesh table at fractional node index x >= 0."""
    i = int(x)
    f = x - i
    return tab[row, i] + f * (tab[row, i + 1] - tab[row, i])


@numba.njit(cache=True, inline="always")
def _rhs(t, q, qd, p, psi, minv, tab, qdd, aux, gen, phys, want_aux=True):
    """Accelerations qdd of the deviation coordinates; fills aux with the output channels.

    ``tab`` (7, z_s M + 1) holds, on M nodes per mesh cycle, the sun-planet mesh stiffness over
    one sun revolution relative to the carrier (cracked tooth included) and its friction arms,
    and the planet-ring mesh stiffness over one cycle and its arms (``_mesh_tables``).
    ``gen`` and ``phys`` are work buffers: generalised forces in q and in the physical angles
    [theta_L, theta_c, theta_s, theta_m, q_n...]."""
    n_pl = psi.shape[0]
    n = q.shape[0]
    ratio = p[P_RATIO]
    b = p[P_B]
    inv_rbs = p[P_INV_RBS]
    inv_rbp = p[P_INV_RBP]
    zr_zp = p[P_ZR_ZP]
    theta_c = q[0] + q[1]
    w_c = qd[0] + qd[1]
    w_s = ratio * w_c + qd[2] * inv_rbs
    w_m = w_s + qd[3]
    phi = (ratio - 1.0) * theta_c + q[2] * inv_rbs  # sun angle relative to the carrier
    w_phi = (ratio - 1.0) * w_c + qd[2] * inv_rbs
    # friction direction: the sliding direction of each pair is fixed by its side of the pitch
    # point (tabulated arms) and by the direction of rotation (regularised sign)
    dir_s = _smooth_sign(w_phi * p[P_INV_W0])
    dir_r = _smooth_sign(w_c * p[P_INV_W0])
    for r in range(n):
        gen[r] = 0.0
        phys[r] = 0.0
    for j in range(n_pl):
        u_n = q[4 + j]
        ud_n = qd[4 + j]
        # --- sun-planet mesh j
        x, x_r = _table_positions(phi, theta_c, psi[j], p)
        k_s = _lookup(tab, 0, x)
        d = q[2] - u_n
        f = _dead_zone(d, b)
        force = 0.0
        if f != 0.0:
            force = k_s * f + p[P_CS] * (qd[2] - ud_n)
        gen[2] -= force
        gen[4 + j] += force
        if p[P_MU_S] > 0.0:
            ff = p[P_MU_S] * abs(force) * dir_s
            t1 = ff * _lookup(tab, 1, x)  # sum over pairs of share * sign * rho_1
            phys[2] -= t1
            phys[1] += t1
            phys[4 + j] += ff * _lookup(tab, 2, x)
        # --- planet-ring mesh j
        k_r = _lookup(tab, 3, x_r)
        f = _dead_zone(u_n, b)
        force_r = 0.0
        if f != 0.0:
            force_r = k_r * f + p[P_CR] * ud_n
        gen[4 + j] -= force_r
        if p[P_MU_R] > 0.0:
            ff = p[P_MU_R] * abs(force_r) * dir_r
            phys[4 + j] -= ff * _lookup(tab, 4, x_r)
            phys[1] += ff * _lookup(tab, 5, x_r)
        if want_aux:
            aux[_N_FIXED + 2 * n_pl + j] = force
            aux[_N_FIXED + 3 * n_pl + j] = force_r
            aux[_N_FIXED + 4 * n_pl + j] = k_s
            aux[_N_FIXED + 5 * n_pl + j] = k_r
            aux[_N_FIXED + 6 * n_pl + j] = d
            aux[_N_FIXED + 7 * n_pl + j] = u_n
            # truth: normal force on the cracked sun tooth (its pair's share of the mesh force)
            aux[_N_FIXED + 8 * n_pl + j] = force * _lookup(tab, 6, x)

    # load-independent losses on the sun: windage c w|w| and tare (regularised sign)
    phys[2] -= p[P_WIND] * w_s * abs(w_s) + p[P_TARE] * _smooth_sign(w_s * p[P_INV_W0])
    # external torques
    phys[3] += p[P_TIN] + p[P_TIN_AMP] * math.sin(p[P_TIN_W] * t)
    phys[0] -= p[P_TLOAD]
    # gen += A^T phys, written out for the sparse A of the coordinate map
    sum_q = 0.0
    for j in range(n_pl):
        sum_q += phys[4 + j]
        gen[4 + j] += phys[4 + j] * inv_rbp
    sun_side = phys[2] + phys[3]
    common = phys[1] + ratio * sun_side + zr_zp * sum_q
    gen[0] += phys[0] + common
    gen[1] += common
    gen[2] += sun_side * inv_rbs
    gen[3] += phys[3]
    # shafts (potential 1/2 K e^2 in their own coordinates)
    t_out = p[P_KOUT] * q[1] + p[P_COUT] * qd[1]
    t_in = p[P_KIN] * q[3] + p[P_CIN] * qd[3]
    gen[1] -= t_out
    gen[3] -= t_in
    for r in range(n):
        acc = 0.0
        for c in range(n):
            acc += minv[r, c] * gen[c]
        qdd[r] = acc

    # outputs (skipped in the RK4 stages that only need the accelerations)
    if not want_aux:
        return
    acc_c = qdd[0] + qdd[1]
    aux[0] = w_m
    aux[1] = w_s
    aux[2] = w_c
    aux[3] = qd[0]
    aux[4] = t_out
    aux[5] = t_in
    aux[8] = p[P_TIN] + p[P_TIN_AMP] * math.sin(p[P_TIN_W] * t)
    aux[6] = ratio * acc_c + qdd[2] * inv_rbs
    aux[7] = acc_c
    for j in range(n_pl):
        aux[_N_FIXED + j] = zr_zp * w_c + qd[4 + j] * inv_rbp
        # absolute planet angular acceleration: theta_c'' - q_n''
        aux[_N_FIXED + n_pl + j] = acc_c - (zr_zp * acc_c + qdd[4 + j] * inv_rbp)


# ---------------------------------------------------------------------------------------------
# quasi-static model of the sun's and planets' local deviations
# ---------------------------------------------------------------------------------------------
#
# Coordinates r = [theta_L, e_out, e_m], e_m = theta_m - i theta_c (the whole twist from the
# motor to the rigid carrier-referred rotation: input shaft plus sun-planet-ring chain); the
# local deviations c = [u_s, u_1 .. u_N] are algebraic. In the equations of the full model,
# M_rr r'' + M_rc c'' = Q_r and M_cr r'' + M_cc c'' = Q_c, the local inertia terms M_rc c''
# and M_cc c'' are dropped (the local modes lie above 27 kHz, far above the measured band) and
# the rigid-body inertial loads M_cr r'' of the sun and planets are kept. With the contact
# state fixed the equations are linear in (c, r''): each planet's force balance gives u_n in
# terms of u_s and the carrier acceleration a_c, the sun's gives u_s in terms of a_c, and the
# rigid equations give a_c in closed form. Mesh damping acts on local rates and is dropped;
# the shaft dampers act on e_out' and e_m'. Mesh phases and friction directions use the rigid
# rotation (u_s / r_bs is ~0.4 % of a tooth pitch).

# work vector layout (the ``gen`` buffer): contact sign of the last solve, time / u_s / u_n of
# the last output evaluation (for the local rates), then per-planet blocks of N
_QS_SIG, _QS_TPREV, _QS_US, _QS_USPREV = 0, 1, 2, 3
_QS_BASE = 8
(_QB_KS, _QB_KR, _QB_A1, _QB_A2, _QB_A4, _QB_A5, _QB_X, _QB_PN, _QB_QN, _QB_AL, _QB_BE, _QB_FS, _QB_FR,
 _QB_UN, _QB_UNPREV) = range(15)
_QS_BLOCKS = 15


@numba.njit(cache=True, inline="always")
def _local_solve_qs(t, r, rd, p, psi, minv, tab, rdd, w):
    """Accelerations rdd of the quasi-static model at (r, rd); fills the work vector ``w`` with
    the local solution (mesh stiffnesses, forces, u_s, u_n, contact sign). Contact: a planet's
    chain sun-planet-ring carries load iff |u_s| > 2 B (both backlash gaps closed), the same for
    every planet; the sign found at the previous call is tried first."""
    n_pl = psi.shape[0]
    b0 = _QS_BASE
    ratio = p[P_RATIO]
    b = p[P_B]
    inv_rbs = p[P_INV_RBS]
    inv_rbp = p[P_INV_RBP]
    theta_c = r[0] + r[1]
    w_c = rd[0] + rd[1]
    phi = (ratio - 1.0) * theta_c
    dir_s = _smooth_sign((ratio - 1.0) * w_c * p[P_INV_W0])
    dir_r = _smooth_sign(w_c * p[P_INV_W0])
    for j in range(n_pl):
        x, x_r = _table_positions(phi, theta_c, psi[j], p)
        w[b0 + _QB_KS * n_pl + j] = _lookup(tab, 0, x)
        w[b0 + _QB_A1 * n_pl + j] = _lookup(tab, 1, x)
        w[b0 + _QB_A2 * n_pl + j] = _lookup(tab, 2, x)
        w[b0 + _QB_X * n_pl + j] = x
        w[b0 + _QB_KR * n_pl + j] = _lookup(tab, 3, x_r)
        w[b0 + _QB_A4 * n_pl + j] = _lookup(tab, 4, x_r)
        w[b0 + _QB_A5 * n_pl + j] = _lookup(tab, 5, x_r)
    w_s = ratio * w_c
    wind = p[P_WIND] * w_s * abs(w_s) + p[P_TARE] * _smooth_sign(w_s * p[P_INV_W0])
    t_in = p[P_TIN] + p[P_TIN_AMP] * math.sin(p[P_TIN_W] * t)
    k_in = p[P_KIN]
    g_s = p[P_QS_GS]
    g_p = p[P_QS_GP]
    sigma = w[_QS_SIG]
    u_s = 0.0
    a_c = 0.0
    for attempt in range(3):
        # per planet: F_s = P_n (u_s - 2 B sigma) + Q_n a_c,  F_r = (alpha F_s - g_p a_c) / beta
        sum_gp = 0.0
        sum_gq = 0.0
        if sigma != 0.0:
            for j in range(n_pl):
                k_s = w[b0 + _QB_KS * n_pl + j]
                k_r = w[b0 + _QB_KR * n_pl + j]
                fs = p[P_MU_S] * sigma * dir_s
                fr = p[P_MU_R] * sigma * dir_r
                al = 1.0 + fs * w[b0 + _QB_A2 * n_pl + j] * inv_rbp
                be = 1.0 + fr * w[b0 + _QB_A4 * n_pl + j] * inv_rbp
                ga = 1.0 + fs * w[b0 + _QB_A1 * n_pl + j] * inv_rbs
                den = al * k_s + be * k_r
                pn = k_s * be * k_r / den
                qn = k_s * g_p / den
                w[b0 + _QB_PN * n_pl + j] = pn
                w[b0 + _QB_QN * n_pl + j] = qn
                w[b0 + _QB_AL * n_pl + j] = al
                w[b0 + _QB_BE * n_pl + j] = be
                sum_gp += ga * pn
                sum_gq += ga * qn
        # sun: K_in (e_m - u_s / r_bs) / r_bs - W / r_bs - sum gamma F_s = g_s a_c  ->  u_s = U0 - U1 a_c
        den_s = k_in * inv_rbs * inv_rbs + sum_gp
        u0 = (k_in * inv_rbs * r[2] - wind * inv_rbs + 2.0 * b * sigma * sum_gp) / den_s
        u1 = (g_s + sum_gq) / den_s
        # generalised forces on r as (value at a_c = 0, slope in a_c)
        t1_0 = t1_1 = t5_0 = t5_1 = sp_0 = sp_1 = 0.0
        if sigma != 0.0:
            fs = p[P_MU_S] * sigma * dir_s
            fr = p[P_MU_R] * sigma * dir_r
            for j in range(n_pl):
                pn = w[b0 + _QB_PN * n_pl + j]
                qn = w[b0 + _QB_QN * n_pl + j]
                al = w[b0 + _QB_AL * n_pl + j]
                be = w[b0 + _QB_BE * n_pl + j]
                f_s0 = pn * (u0 - 2.0 * b * sigma)
                f_s1 = qn - pn * u1
                f_r0 = al * f_s0 / be
                f_r1 = (al * f_s1 - g_p) / be
                a1 = w[b0 + _QB_A1 * n_pl + j]
                t1_0 += fs * a1 * f_s0
                t1_1 += fs * a1 * f_s1
                a5 = w[b0 + _QB_A5 * n_pl + j]
                t5_0 += fr * a5 * f_r0
                t5_1 += fr * a5 * f_r1
                a2 = w[b0 + _QB_A2 * n_pl + j]
                a4 = w[b0 + _QB_A4 * n_pl + j]
                sp_0 += fs * a2 * f_s0 - fr * a4 * f_r0
                sp_1 += fs * a2 * f_s1 - fr * a4 * f_r1
        # tau_c = T1 + T5, tau_s = -T1 - W; rows: theta_L, e_out, e_m
        c0 = (t1_0 + t5_0) + ratio * (-t1_0 - wind + t_in) + p[P_ZR_ZP] * sp_0
        c1 = (t1_1 + t5_1) + ratio * (-t1_1) + p[P_ZR_ZP] * sp_1
        e_in0 = r[2] - u0 * inv_rbs
        q0_0 = c0 - p[P_TLOAD]
        q1_0 = c0 - p[P_KOUT] * r[1] - p[P_COUT] * rd[1]
        q2_0 = t_in - k_in * e_in0 - p[P_CIN] * rd[2]
        q2_1 = k_in * u1 * inv_rbs  # d(-K_in e_in)/d a_c
        m0 = minv[0, 0] * q0_0 + minv[0, 1] * q1_0 + minv[0, 2] * q2_0
        m1 = minv[1, 0] * q0_0 + minv[1, 1] * q1_0 + minv[1, 2] * q2_0
        s0 = minv[0, 0] * c1 + minv[0, 1] * c1 + minv[0, 2] * q2_1
        s1 = minv[1, 0] * c1 + minv[1, 1] * c1 + minv[1, 2] * q2_1
        a_c = (m0 + m1) / (1.0 - s0 - s1)
        u_s = u0 - u1 * a_c
        new_sigma = 1.0 if u_s > 2.0 * b else (-1.0 if u_s < -2.0 * b else 0.0)
        if new_sigma == sigma:
            break
        sigma = new_sigma
    w[_QS_SIG] = sigma
    w[_QS_US] = u_s
    q0_0 = c0 + c1 * a_c - p[P_TLOAD]
    q1_0 = c0 + c1 * a_c - p[P_KOUT] * r[1] - p[P_COUT] * rd[1]
    q2_0 = t_in - k_in * (r[2] - u_s * inv_rbs) - p[P_CIN] * rd[2]
    for i in range(3):
        rdd[i] = minv[i, 0] * q0_0 + minv[i, 1] * q1_0 + minv[i, 2] * q2_0
    for j in range(n_pl):
        f_s = f_r = 0.0
        u_n = 0.5 * u_s
        if sigma != 0.0:
            f_s = w[b0 + _QB_PN * n_pl + j] * (u_s - 2.0 * b * sigma) + w[b0 + _QB_QN * n_pl + j] * a_c
            f_r = (w[b0 + _QB_AL * n_pl + j] * f_s - g_p * a_c) / w[b0 + _QB_BE * n_pl + j]
            u_n = f_r / w[b0 + _QB_KR * n_pl + j] + b * sigma
        w[b0 + _QB_FS * n_pl + j] = f_s
        w[b0 + _QB_FR * n_pl + j] = f_r
        w[b0 + _QB_UN * n_pl + j] = u_n
    return a_c


@numba.njit(cache=True, inline="always")
def _rhs_qs(t, q, qd, p, psi, minv, tab, qdd, aux, gen, phys, want_aux=True):
    """``_rhs`` of the quasi-static model (state q = [theta_L, e_out, e_m]); the output channels
    are those of the full model, with the local rates from the change of the local solution
    since the previous output evaluation."""
    a_c = _local_solve_qs(t, q, qd, p, psi, minv, tab, qdd, gen)
    if not want_aux:
        return
    n_pl = psi.shape[0]
    b0 = _QS_BASE
    ratio = p[P_RATIO]
    inv_rbs = p[P_INV_RBS]
    inv_rbp = p[P_INV_RBP]
    w_c = qd[0] + qd[1]
    u_s = gen[_QS_US]
    dt_prev = t - gen[_QS_TPREV]
    inv_dt = 1.0 / dt_prev if dt_prev > 0.0 else 0.0
    us_dot = (u_s - gen[_QS_USPREV]) * inv_dt
    aux[0] = ratio * w_c + qd[2]
    aux[1] = ratio * w_c + us_dot * inv_rbs
    aux[2] = w_c
    aux[3] = qd[0]
    aux[4] = p[P_KOUT] * q[1] + p[P_COUT] * qd[1]
    aux[5] = p[P_KIN] * (q[2] - u_s * inv_rbs) + p[P_CIN] * qd[2]
    aux[6] = ratio * a_c
    aux[7] = a_c
    aux[8] = p[P_TIN] + p[P_TIN_AMP] * math.sin(p[P_TIN_W] * t)
    for j in range(n_pl):
        u_n = gen[b0 + _QB_UN * n_pl + j]
        un_dot = (u_n - gen[b0 + _QB_UNPREV * n_pl + j]) * inv_dt
        f_s = gen[b0 + _QB_FS * n_pl + j]
        aux[_N_FIXED + j] = p[P_ZR_ZP] * w_c + un_dot * inv_rbp
        aux[_N_FIXED + n_pl + j] = a_c - p[P_ZR_ZP] * a_c
        aux[_N_FIXED + 2 * n_pl + j] = f_s
        aux[_N_FIXED + 3 * n_pl + j] = gen[b0 + _QB_FR * n_pl + j]
        aux[_N_FIXED + 4 * n_pl + j] = gen[b0 + _QB_KS * n_pl + j]
        aux[_N_FIXED + 5 * n_pl + j] = gen[b0 + _QB_KR * n_pl + j]
        aux[_N_FIXED + 6 * n_pl + j] = u_s - u_n
        aux[_N_FIXED + 7 * n_pl + j] = u_n
        aux[_N_FIXED + 8 * n_pl + j] = f_s * _lookup(tab, 6, gen[b0 + _QB_X * n_pl + j])
        gen[b0 + _QB_UNPREV * n_pl + j] = u_n
    gen[_QS_TPREV] = t
    gen[_QS_USPREV] = u_s


@numba.njit(cache=True, inline="always")
def _motor_twist(kind, q, p):
    """theta_m - i theta_c of a state (or the same rate of a rate vector)."""
    if kind == FULL:
        return q[2] * p[P_INV_RBS] + q[3]
    return q[2]


@numba.njit(cache=True, inline="always")
def _model_rhs(kind, t, q, qd, p, psi, minv, tab, qdd, aux, gen, phys, want_aux):
    if kind == FULL:
        _rhs(t, q, qd, p, psi, minv, tab, qdd, aux, gen, phys, want_aux)
    else:
        _rhs_qs(t, q, qd, p, psi, minv, tab, qdd, aux, gen, phys, want_aux)


@numba.njit(cache=True)
def _model_signature(kind, t, q, qd, p, psi, minv, tab, gen, phys):
    """Contact state: the full model's bit mask of meshes in contact at (q, qd), or the
    quasi-static chain's sign (-1, 0, 1) found by the latest right-hand-side evaluation (the
    last RK4 stage at the end of a step)."""
    if kind == FULL:
        return _contact_signature(q, p, psi.shape[0])
    return int(gen[_QS_SIG])


@numba.njit(cache=True)
def _model_breakpoints(kind, q, qd, p, psi, dt, out):
    if kind == FULL:
        return _breakpoints(q, qd, p, psi, dt, out)
    theta_c = q[0] + q[1]
    w_c = qd[0] + qd[1]
    return _breakpoint_times(theta_c, w_c, (p[P_RATIO] - 1.0) * theta_c, (p[P_RATIO] - 1.0) * w_c, p, psi, dt, out)


@numba.njit(cache=True)
def _rk4_step(kind, t, q, qd, h, p, psi, minv, tab, k1q, buf, aux, gen, phys):
    """One classical RK4 step of the model ``kind`` (``_model_rhs``), in place; k1q is the stage-1 acceleration already evaluated
    at (q, qd). ``buf`` is a (8, n) work array. theta_L is wrapped to [0, period)."""
    n = q.shape[0]
    q2, qd2, q3, qd3, q4, qd4, k2q, k3q = buf[0], buf[1], buf[2], buf[3], buf[4], buf[5], buf[6], buf[7]
    for i in range(n):
        q2[i] = q[i] + 0.5 * h * qd[i]
        qd2[i] = qd[i] + 0.5 * h * k1q[i]
    _model_rhs(kind, t + 0.5 * h, q2, qd2, p, psi, minv, tab, k2q, aux, gen, phys, False)
    for i in range(n):
        q3[i] = q[i] + 0.5 * h * qd2[i]
        qd3[i] = qd[i] + 0.5 * h * k2q[i]
    _model_rhs(kind, t + 0.5 * h, q3, qd3, p, psi, minv, tab, k3q, aux, gen, phys, False)
    for i in range(n):
        q4[i] = q[i] + h * qd3[i]
        qd4[i] = qd[i] + h * k3q[i]
    k4q = q2  # q2 is no longer needed
    _model_rhs(kind, t + h, q4, qd4, p, psi, minv, tab, k4q, aux, gen, phys, False)
    for i in range(n):
        q[i] += h / 6.0 * (qd[i] + 2.0 * qd2[i] + 2.0 * qd3[i] + qd4[i])
        qd[i] += h / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i])
    period = p[P_PERIOD]
    if q[0] >= period or q[0] < 0.0:
        q[0] = q[0] % period


@numba.njit(cache=True, inline="always")
def _first_crossing(x0, rate, edge, horizon):
    """Time until the position x0 (in mesh cycles, moving at ``rate`` cycles/s) next crosses
    a point congruent to ``edge`` mod 1; inf if not within ``horizon``."""
    if rate > 0.0:
        target = math.floor(x0 - edge) + 1.0 + edge
    elif rate < 0.0:
        target = math.ceil(x0 - edge) - 1.0 + edge
    else:
        return math.inf
    t = (target - x0) / rate
    return t if t < horizon else math.inf


@numba.njit(cache=True)
def _breakpoints(q, qd, p, psi, dt, out):
    """Times in (0, dt) at which a mesh position crosses the edge of a stiffness-table cell that
    holds a contact start or end (a jump in stiffness, ramped over one cell); sorted, written to
    ``out``; returns their number. Positions advance at the current rates (linear in time over
    one step)."""
    theta_c = q[0] + q[1]
    w_c = qd[0] + qd[1]
    phi = (p[P_RATIO] - 1.0) * theta_c + q[2] * p[P_INV_RBS]
    w_phi = (p[P_RATIO] - 1.0) * w_c + qd[2] * p[P_INV_RBS]
    return _breakpoint_times(theta_c, w_c, phi, w_phi, p, psi, dt, out)


@numba.njit(cache=True)
def _breakpoint_times(theta_c, w_c, phi, w_phi, p, psi, dt, out):
    """``_breakpoints`` for a carrier angle and rate and a sun angle relative to the carrier
    and its rate."""
    n_pl = psi.shape[0]
    count = 0
    for j in range(n_pl):
        x_s = (phi - psi[j]) * p[P_ZS_2PI]
        r_s = w_phi * p[P_ZS_2PI]
        x_r = (theta_c + psi[j]) * p[P_ZR_2PI] + p[P_GAMMA]
        r_r = w_c * p[P_ZR_2PI]
        for e in range(4):
            # the split lands 1e-5 dt past the predicted crossing, so the rest of the step is
            # surely on the far side (prediction error ~ acceleration dt^2, far smaller)
            t_s = _first_crossing(x_s, r_s, p[P_EDGES_S + e], dt) + 1e-5 * dt
            if t_s < dt:
                out[count] = t_s
                count += 1
            t_r = _first_crossing(x_r, r_r, p[P_EDGES_R + e], dt) + 1e-5 * dt
            if t_r < dt:
                out[count] = t_r
                count += 1
    # insertion sort (a handful of entries)
    for i in range(1, count):
        v = out[i]
        k = i - 1
        while k >= 0 and out[k] > v:
            out[k + 1] = out[k]
            k -= 1
        out[k + 1] = v
    return count


@numba.njit(cache=True)
def _step(kind, t, q, qd, dt, p, psi, minv, tab, k1, buf, scratch, gen, phys, qs, qds, bps):
    """One step of the model ``kind`` (``_model_rhs``) from (q, qd) at time t, k1 already
    evaluated there.

    The step is split at the times the meshes cross the edges of the stiffness jumps (so no
    RK4 stage straddles a jump), and a step in which a mesh enters or leaves the backlash dead
    zone is redone with 16 RK4 sub-steps."""
    sig0 = _model_signature(kind, t, q, qd, p, psi, minv, tab, gen, phys)
    qs[:] = q
    qds[:] = qd
    n_bp = _model_breakpoints(kind, q, qd, p, psi, dt, bps)
    if n_bp == 0:
        _rk4_step(kind, t, q, qd, dt, p, psi, minv, tab, k1, buf, scratch, gen, phys)
    else:
        t_prev = 0.0
        for i in range(n_bp + 1):
            t_next = bps[i] if i < n_bp else dt
            h = t_next - t_prev
            if h > 1e-9 * dt:
                if i > 0:
                    _model_rhs(kind, t + t_prev, q, qd, p, psi, minv, tab, k1, scratch, gen, phys, False)
                _rk4_step(kind, t + t_prev, q, qd, h, p, psi, minv, tab, k1, buf, scratch, gen, phys)
                t_prev = t_next
    if _model_signature(kind, t + dt, q, qd, p, psi, minv, tab, gen, phys) != sig0:
        q[:] = qs
        qd[:] = qds
        h = dt / 16
        for s in range(16):
            _model_rhs(kind, t + s * h, q, qd, p, psi, minv, tab, k1, scratch, gen, phys, False)
            _rk4_step(kind, t + s * h, q, qd, h, p, psi, minv, tab, k1, buf, scratch, gen, phys)


@numba.njit(cache=True)
def _workspace(n, n_aux, n_pl):
    """Work arrays of the stepping functions: (aux, scratch, gen, phys, buf, k1, qs, qds, bps);
    ``gen`` is long enough to hold the quasi-static model's state and work (``_QS_WORK``)."""
    return (np.zeros(n_aux), np.zeros(n_aux), np.zeros(max(n, _QS_BASE + _QS_BLOCKS * n_pl)), np.zeros(n),
            np.zeros((8, n)), np.empty(n), np.empty(n), np.empty(n), np.empty(8 * n_pl))


@numba.njit(cache=True)
def _integrate(kind, q0, qd0, t0, dt, n_blocks, steps_per_block, p, psi, minv, tab, out):
    """``_integrate_kind`` for a run-time model kind (compiles both models: for the batch)."""
    if kind == FULL:
        return _integrate_full(q0, qd0, t0, dt, n_blocks, steps_per_block, p, psi, minv, tab, out)
    return _integrate_quasi_static(q0, qd0, t0, dt, n_blocks, steps_per_block, p, psi, minv, tab, out)


# One compiled entry point per model, chosen in Python (``_INTEGRATORS``), so that a run compiles
# only its own model's kernel; ``_integrate_kind`` gets the kind as a literal.
@numba.njit(cache=True)
def _integrate_full(q0, qd0, t0, dt, n_blocks, steps_per_block, p, psi, minv, tab, out):
    return _integrate_kind(FULL, q0, qd0, t0, dt, n_blocks, steps_per_block, p, psi, minv, tab, out)


@numba.njit(cache=True)
def _integrate_quasi_static(q0, qd0, t0, dt, n_blocks, steps_per_block, p, psi, minv, tab, out):
    return _integrate_kind(QUASI_STATIC, q0, qd0, t0, dt, n_blocks, steps_per_block, p, psi, minv, tab, out)


@numba.njit(cache=True)
def _integrate_kind(kind, q0, qd0, t0, dt, n_blocks, steps_per_block, p, psi, minv, tab, out):
    """Integrate n_blocks x steps_per_block steps from time t0; out[block, channel] = the
    channels' time average over the block by the trapezoidal rule on the step instants (second
    order, so the average does not depend on the step to first order)."""
    kind = literally(kind)  # one compiled version per model, its other branches pruned
    q = q0.copy()
    qd = qd0.copy()
    n_aux = out.shape[1]
    aux, scratch, gen, phys, buf, k1, qs, qds, bps = _workspace(q0.shape[0], n_aux, psi.shape[0])
    acc = np.zeros(n_aux)
    k = 0
    _model_rhs(kind, t0, q, qd, p, psi, minv, tab, k1, aux, gen, phys, True)
    for blk in range(n_blocks):
        for c in range(n_aux):
            acc[c] = 0.5 * aux[c]
        for s in range(steps_per_block):
            t = t0 + k * dt
            if s > 0:
                for c in range(n_aux):
                    acc[c] += aux[c]
            _step(kind, t, q, qd, dt, p, psi, minv, tab, k1, buf, scratch, gen, phys, qs, qds, bps)
            k += 1
            _model_rhs(kind, t0 + k * dt, q, qd, p, psi, minv, tab, k1, aux, gen, phys, True)
        for c in range(n_aux):
            out[blk, c] = (acc[c] + 0.5 * aux[c]) / steps_per_block
    return q, qd


@numba.njit(cache=True)
def _integrate_states(kind, q0, qd0, dt, n_steps, p, psi, minv, tab, n_aux):
    """Every step's state (for validation): returns q (n_steps+1, n) and qd."""
    if kind == FULL:
        return _integrate_states_kind(FULL, q0, qd0, dt, n_steps, p, psi, minv, tab, n_aux)
    return _integrate_states_kind(QUASI_STATIC, q0, qd0, dt, n_steps, p, psi, minv, tab, n_aux)


@numba.njit(cache=True)
def _integrate_states_kind(kind, q0, qd0, dt, n_steps, p, psi, minv, tab, n_aux):
    kind = literally(kind)
    n = q0.shape[0]
    qs_out = np.empty((n_steps + 1, n))
    qds_out = np.empty((n_steps + 1, n))
    q = q0.copy()
    qd = qd0.copy()
    _, scratch, gen, phys, buf, k1, qs, qds, bps = _workspace(n, n_aux, psi.shape[0])
    qs_out[0] = q
    qds_out[0] = qd
    for k in range(n_steps):
        t = k * dt
        _model_rhs(kind, t, q, qd, p, psi, minv, tab, k1, scratch, gen, phys, False)
        _step(kind, t, q, qd, dt, p, psi, minv, tab, k1, buf, scratch, gen, phys, qs, qds, bps)
        qs_out[k + 1] = q
        qds_out[k + 1] = qd
    return qs_out, qds_out


@numba.njit(cache=True)
def _rhs_first_order(t, y, p, psi, minv, tab, n_aux):
    """dy/dt for y = [q, qd] (the same compiled right-hand side, for scipy's solve_ivp)."""
    n = y.shape[0] // 2
    q = y[:n].copy()
    qd = y[n:].copy()
    qdd = np.empty(n)
    _rhs(t, q, qd, p, psi, minv, tab, qdd, np.zeros(n_aux), np.zeros(n), np.zeros(n))
    out = np.empty(2 * n)
    out[:n] = qd
    out[n:] = qdd
    return out


@numba.njit(cache=True, parallel=True)
def _integrate_batch(kind, q0s, qd0s, t0, dt, n_blocks, steps_per_block, ps, psi, minv, tabs, h, factor, outs):
    """Cases in parallel: integrate into block averages, then decimate each case's channels."""
    n_aux = outs.shape[1]
    for i in numba.prange(q0s.shape[0]):
        blocks = np.empty((n_blocks, n_aux))
        _integrate(kind, q0s[i], qd0s[i], t0, dt, n_blocks, steps_per_block, ps[i], psi, minv, tabs[i], blocks)
        _fir_decimate_into(blocks, h, factor, np.arange(n_aux), 0, outs[i])


# ---------------------------------------------------------------------------------------------
# Python side: model assembly, cases, results
# ---------------------------------------------------------------------------------------------


#: Model fidelities (``GearboxModel(fidelity=...)``) and their kernel kinds.
FIDELITIES = {"full": FULL, "quasi_static": QUASI_STATIC}
_INTEGRATORS = {FULL: _integrate_full, QUASI_STATIC: _integrate_quasi_static}

#: Coordinates of the quasi-static model among the full model's q = [theta_L, e_out, u_s,
#: e_in, u_n]: theta_L, e_out and e_m = e_in + u_s / r_bs.
_QS_RETAINED = [0, 1, 3]


@dataclass(frozen=True)
class GearboxCase:
    """One operating point of the bench: torque on the motor side, output speed held by a
    dynamometer (``load="speed"``) or a torque on the load inertia (``load="torque"``)."""

    sun_speed_rpm: float
    input_torque_nm: float
    crack_depth_m: float = 0.0
    temperature_c: float = 20.0
    load: str = "speed"
    load_torque_nm: float | None = None
    """For ``load="torque"``: torque on the load inertia (default i x input torque)."""
    initial_carrier_angle_rad: float = 0.0
    input_torque_amplitude_nm: float = 0.0
    """Optional sinusoidal part of the input torque, T_in(t) = T + A sin(2 pi f t)."""
    input_torque_frequency_hz: float = 0.0
    friction_speed_rpm: float | None = None
    """Sun speed at which the friction coefficient is evaluated (default: sun_speed_rpm);
    for runs that start from rest or vary their speed."""

    def __post_init__(self):
        if self.load not in ("speed", "torque"):
            raise ValueError(f"GearboxCase.load: value {self.load!r} must be 'speed' or 'torque'")
        if not math.isfinite(self.sun_speed_rpm) or abs(self.sun_speed_rpm) > 2e4:
            raise ValueError(f"GearboxCase.sun_speed_rpm: value {self.sun_speed_rpm!r} must be finite, |n| <= 20000 rpm")
        if not math.isfinite(self.input_torque_nm):
            raise ValueError(f"GearboxCase.input_torque_nm: value {self.input_torque_nm!r} must be finite")
        if self.crack_depth_m < 0:
            raise ValueError(f"GearboxCase.crack_depth_m: value {self.crack_depth_m!r} must be >= 0")


@dataclass
class GearboxResult:
    """Decimated signals of one simulation (SI units, names carry the unit)."""

    time_s: np.ndarray
    signals: dict[str, np.ndarray]
    sample_rate_hz: float
    case: GearboxCase
    params: GearboxParameters
    solver_step_s: float
    f_mesh_hz: float
    f_sp_hz: float
    friction_coefficient_sun_planet: float
    friction_coefficient_planet_ring: float
    info: dict = field(default_factory=dict)

    @property
    def efficiency(self) -> float:
        """Mean output power over mean input power (motor side)."""
        p_out = np.mean(self.signals["output_torque_nm"] * self.signals["load_speed_rad_s"])
        p_in = np.mean(self.case.input_torque_nm * self.signals["motor_speed_rad_s"])
        return float(p_out / p_in)

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame({"time_s": self.time_s, **self.signals})


class GearboxModel:
    """The gearbox and drive line of a preset, ready to simulate (stiffness tables, mass
    matrix, time step). ``stiffness``: 'potential_energy' (default), 'kuang_yang', or
    'constant' (ISO mean, time-invariant; for the conservation check). ``fidelity``: 'full'
    (every coordinate dynamic) or 'quasi_static' (the sun's and planets' local deviations
    algebraic, ``_local_solve_qs``: drops the local modes, which allows a ~6x longer step)."""

    def __init__(self, params: GearboxParameters, stiffness: str = "potential_energy",
                 losses=None, include_losses: bool = True, backlash: bool = True,
                 damping: bool = True, tables: StiffnessTables | None = None,
                 sign_smoothing_speed_rad_s: float = 0.1, fidelity: str = "full"):
        from simulator.losses import LossParameters

        if fidelity not in FIDELITIES:
            raise ValueError(f"fidelity: value {fidelity!r} must be one of {', '.join(map(repr, FIDELITIES))}")
        self.fidelity = fidelity
        self.kind = FIDELITIES[fidelity]
        self.params = params
        self.stiffness = stiffness
        self.losses = losses if losses is not None else LossParameters()
        self.include_losses = include_losses
        self.backlash = backlash
        self.damping = damping
        self.w0 = sign_smoothing_speed_rad_s
        if stiffness not in ("potential_energy", "kuang_yang", "constant"):
            raise ValueError(
                f"stiffness: value {stiffness!r} must be 'potential_energy', 'kuang_yang' or 'constant'")
        gs = params.gear_set
        self.sp, self.rp = sun_planet_mesh(gs), planet_ring_mesh(gs)
        if tables is None:
            method = "kuang_yang" if stiffness == "kuang_yang" else "potential_energy"
            tables = build_stiffness_tables(params, method=method)
        self.tables = tables
        self._assemble()

    # --- mass matrix and linearised frequencies ----------------------------------------------
    def _assemble(self):
        gs, mat, dl = self.params.gear_set, self.params.material, self.params.drive_line
        n_pl = gs.n_planets
        n = 4 + n_pl
        i = gs.ratio
        rbs = self.sp.gear1.base_radius_m
        rbp = self.sp.gear2.base_radius_m
        self.rbs, self.rbp, self.rbr = rbs, rbp, self.rp.gear2.base_radius_m
        i_s = gs.inertia_kg_m2("sun", mat)
        i_p = gs.inertia_kg_m2("planet", mat)
        i_c = gs.carrier_inertia_kg_m2 + gs.planet_orbital_inertia_kg_m2(mat)
        self.inertias = {"motor": dl.motor_inertia_kg_m2, "sun": i_s, "planet": i_p,
                         "carrier": i_c, "load": dl.load_inertia_kg_m2}
        # physical angles [theta_L, theta_c, theta_s, theta_m, q_1..q_N] = A q
        a = np.zeros((n, n))
        a[0, 0] = 1.0
        a[1, 0] = a[1, 1] = 1.0
        a[2, 0] = a[2, 1] = i
        a[2, 2] = 1.0 / rbs
        a[3, :] = a[2, :]
        a[3, 3] = 1.0
        zr_zp = gs.ring_teeth / gs.planet_teeth
        for j in range(n_pl):
            a[4 + j, 0] = a[4 + j, 1] = zr_zp
            a[4 + j, 4 + j] = 1.0 / rbp
        m_phys = np.zeros((n, n))
        m_phys[0, 0] = dl.load_inertia_kg_m2
        m_phys[1, 1] = i_c + n_pl * i_p
        m_phys[2, 2] = i_s
        m_phys[3, 3] = dl.motor_inertia_kg_m2
        for j in range(n_pl):
            m_phys[4 + j, 4 + j] = i_p
            m_phys[1, 4 + j] = m_phys[4 + j, 1] = -i_p
        self.a_mat = a
        self.mass_matrix = a.T @ m_phys @ a
        self.minv_torque = np.linalg.inv(self.mass_matrix)
        self.minv_speed = np.zeros((n, n))
        self.minv_speed[1:, 1:] = np.linalg.inv(self.mass_matrix[1:, 1:])
        # quasi-static model: rigid-body mass matrix in [theta_L, e_out, e_m] (the same rows of
        # the full model's, u = 0) and the sun's / planets' inertial loads per carrier acceleration
        m_r = self.mass_matrix[np.ix_(_QS_RETAINED, _QS_RETAINED)]
        self.qs_minv_torque = np.linalg.inv(m_r)
        self.qs_minv_speed = np.zeros((3, 3))
        self.qs_minv_speed[1:, 1:] = np.linalg.inv(m_r[1:, 1:])
        self.qs_sun_load = i_s * i / rbs
        self.qs_planet_load = i_p / rbp * (zr_zp - 1.0)
        # mesh stiffness levels
        if self.stiffness == "constant":
            from simulator.stiffness import constant_mesh_stiffness

            self.k_sp_mean = constant_mesh_stiffness(gs, self.sp)
            self.k_rp_mean = constant_mesh_stiffness(gs, self.rp)
            self.k_sp_max, self.k_rp_max = self.k_sp_mean, self.k_rp_mean
        else:
            self.k_sp_mean = self.tables.mean_mesh_sun_planet()
            self.k_rp_mean = self.tables.mean_mesh_planet_ring()
            phi = np.linspace(0, 2 * math.pi / gs.sun_teeth, 2001)
            self.k_sp_max = float(self.tables.sun_planet_mesh(phi, 0).max())
            th = np.linspace(0, 2 * math.pi / gs.ring_teeth, 2001)
            self.k_rp_max = float(self.tables.planet_ring_mesh(th, 0).max())
        zeta = dl.mesh_damping_ratio if self.damping else 0.0
        m_s, m_p = i_s / rbs**2, i_p / rbp**2
        self.c_sp = 2 * zeta * math.sqrt(self.k_sp_mean * m_s * m_p / (m_s + m_p))
        self.c_rp = 2 * zeta * math.sqrt(self.k_rp_mean * m_p)
        # shaft damping on each shaft's two-body mode: the end inertia against the rest of the
        # drive line reflected to that shaft (rigid-body inertia M_q[0, 0] at the carrier)
        zsh = dl.shaft_damping_ratio if self.damping else 0.0
        j_total_carrier = self.mass_matrix[0, 0]
        j_m, j_l = dl.motor_inertia_kg_m2, dl.load_inertia_kg_m2
        j_rest_motor = (j_total_carrier - j_m * i**2) / i**2
        j_in = j_m * j_rest_motor / (j_m + j_rest_motor)
        j_rest_load = j_total_carrier - j_l
        j_out = j_l * j_rest_load / (j_l + j_rest_load)
        self.c_in = 2 * zsh * math.sqrt(dl.input_shaft_stiffness_n_m_per_rad * j_in)
        self.c_out = 2 * zsh * math.sqrt(dl.output_shaft_stiffness_n_m_per_rad * j_out)

    def stiffness_matrix(self, k_sp: float, k_rp: float) -> np.ndarray:
        """Linearised stiffness matrix in q (all meshes in contact with the given stiffness)."""
        n_pl = self.params.gear_set.n_planets
        dl = self.params.drive_line
        n = 4 + n_pl
        k = np.zeros((n, n))
        k[1, 1] = dl.output_shaft_stiffness_n_m_per_rad
        k[3, 3] = dl.input_shaft_stiffness_n_m_per_rad
        for j in range(n_pl):  # d_s = u_s - u_j, d_r = u_j
            k[2, 2] += k_sp
            k[2, 4 + j] -= k_sp
            k[4 + j, 2] -= k_sp
            k[4 + j, 4 + j] += k_sp + k_rp
        return k

    def quasi_static_linear_system(self, k_sp: float, k_rp: float) -> tuple[np.ndarray, np.ndarray]:
        """(M_red, K_red) of the quasi-static model linearised with all meshes in contact, in
        r = [theta_L, e_out, e_m]: with y = [r, c] (c = [u_s, u_n]), M_cr r'' = -K_cr r - K_cc c
        gives c, and M_rr r'' = -K_rr r - K_rc c becomes M_red r'' = -K_red r with
        M_red = M_rr - K_rc K_cc^-1 M_cr and K_red = K_rr - K_rc K_cc^-1 K_cr."""
        n = 4 + self.params.gear_set.n_planets
        t = np.zeros((n, n))  # q = T y, y = [theta_L, e_out, e_m, u_s, u_n]
        t[0, 0] = t[1, 1] = 1.0
        t[2, 3] = 1.0
        t[3, 2], t[3, 3] = 1.0, -1.0 / self.rbs
        t[4:, 4:] = np.eye(n - 4)
        m_y = t.T @ self.mass_matrix @ t
        k_y = t.T @ self.stiffness_matrix(k_sp, k_rp) @ t
        r, c = slice(0, 3), slice(3, n)
        kcc_inv_kcr = np.linalg.solve(k_y[c, c], k_y[c, r])
        kcc_inv_mcr = np.linalg.solve(k_y[c, c], m_y[c, r])
        return m_y[r, r] - k_y[r, c] @ kcc_inv_mcr, k_y[r, r] - k_y[r, c] @ kcc_inv_kcr

    def damping_matrix(self) -> np.ndarray:
        """Linear viscous damping matrix in q (mesh and shaft dampers)."""
        n_pl = self.params.gear_set.n_planets
        c = np.zeros((4 + n_pl, 4 + n_pl))
        c[1, 1] = self.c_out
        c[3, 3] = self.c_in
        for j in range(n_pl):
            c[2, 2] += self.c_sp
            c[2, 4 + j] -= self.c_sp
            c[4 + j, 2] -= self.c_sp
            c[4 + j, 4 + j] += self.c_sp + self.c_rp
        return c

    def settling_time_s(self, load: str = "speed", decades: float = 3.0) -> float:
        """Time for the slowest damped mode of the linearised system (mean stiffness) to decay
        by ``decades`` orders of magnitude: the start-up transient discarded by ``simulate``."""
        k = self.stiffness_matrix(self.k_sp_mean, self.k_rp_mean)
        m, c = self.mass_matrix, self.damping_matrix()
        if load == "speed":
            k, m, c = k[1:, 1:], m[1:, 1:], c[1:, 1:]
        n = k.shape[0]
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = -np.linalg.solve(m, k)
        a[n:, n:] = -np.linalg.solve(m, c)
        lam = np.linalg.eigvals(a)
        rates = -lam.real[np.abs(lam) > 1e-6 * np.abs(lam).max()]
        rate = rates[rates > 0].min() if np.any(rates > 0) else 1.0
        return decades * math.log(10.0) / rate

    def natural_frequencies_hz(self, load: str = "speed", stiffest: bool = True) -> np.ndarray:
        """Undamped natural frequencies of the linearised system (maximum mesh stiffness by
        default), ascending; the rigid mode (torque load) is dropped."""
        k_sp, k_rp = (self.k_sp_max, self.k_rp_max) if stiffest else (self.k_sp_mean, self.k_rp_mean)
        k = self.stiffness_matrix(k_sp, k_rp)
        m = self.mass_matrix
        if self.kind == QUASI_STATIC:
            m, k = self.quasi_static_linear_system(k_sp, k_rp)
        if load == "speed":
            k, m = k[1:, 1:], m[1:, 1:]
        w2 = np.linalg.eigvals(np.linalg.solve(m, k)).real
        w2 = np.sort(w2[w2 > 1e-10 * max(w2.max(), 1.0)])  # drops only the rigid mode (w2 ~ 0)
        return np.sqrt(w2) / (2 * math.pi)

    def max_stable_step_s(self, omega_dt: float | None = None) -> float:
        """Step for omega_max dt = ``omega_dt`` (the accuracy criterion, module docstring;
        default ``OMEGA_DT``, ``QS_OMEGA_DT`` for the quasi-static model)."""
        if omega_dt is None:
            omega_dt = OMEGA_DT if self.kind == FULL else QS_OMEGA_DT
        f_max = max(self.natural_frequencies_hz("speed").max(), self.natural_frequencies_hz("torque").max())
        return omega_dt / (2 * math.pi * f_max)

    # --- frequencies of an operating point ---------------------------------------------------
    def frequencies_hz(self, sun_speed_rpm: float) -> dict[str, float]:
        """f_s, f_c, f_mesh = z_r f_c, f_sp = N (f_s - f_c) (PHYSICS.md section 3)."""
        gs = self.params.gear_set
        f_s = sun_speed_rpm / 60.0
        f_c = f_s / gs.ratio
        return {"f_sun_hz": f_s, "f_carrier_hz": f_c, "f_mesh_hz": gs.ring_teeth * f_c,
                "f_sp_hz": gs.n_planets * (f_s - f_c)}

    # --- per-case parameter vector and initial state -----------------------------------------
    def _friction(self, case: GearboxCase) -> tuple[float, float, float, float]:
        """mu per mesh at the operating point and the windage coefficient / tare torque."""
        from simulator import losses as L

        if not self.include_losses:
            return 0.0, 0.0, 0.0, 0.0
        gs = self.params.gear_set
        lp = self.losses
        speed_rpm = case.sun_speed_rpm if case.friction_speed_rpm is None else case.friction_speed_rpm
        w_s = abs(speed_rpm) * 2 * math.pi / 60
        w_c = w_s / gs.ratio
        eta_oil = float(self.params.lubricant.dynamic_viscosity_pa_s(case.temperature_c))
        f_n = abs(case.input_torque_nm) / (gs.n_planets * self.rbs)  # per sun-planet mesh
        w_ps = (w_s - w_c) * gs.sun_teeth / gs.planet_teeth  # planet relative to carrier
        mu_s = mu_r = 0.0
        if lp.include_mesh_friction and f_n > 0 and w_s > 0:
            mu_s = L.mesh_friction_coefficient(lp, self.sp, f_n, gs.face_width_m, w_s - w_c, w_ps, eta_oil)
            mu_r = L.mesh_friction_coefficient(lp, self.rp, f_n, gs.face_width_m, w_ps, w_c, eta_oil)
        wind = 0.0
        tare = 0.0
        if lp.include_windage and w_s != 0:
            wind = float(L.windage_torque_nm(lp, gs, abs(w_s), case.temperature_c)) / w_s**2
        if lp.include_tare:
            tare = float(L.tare_torque_nm(lp, gs, abs(w_s), case.temperature_c))
        return float(mu_s), float(mu_r), wind, tare

    def mesh_tables(self, crack_depth_m: float = 0.0) -> np.ndarray:
        """The kernel's mesh tables on M = TABLE_NODES_PER_CYCLE nodes per mesh cycle:

        rows 0-2: sun-planet mesh stiffness over one sun revolution relative to the carrier
        (position in tooth pitches from tooth 0's entry into the mesh, tooth 0 cracked) and the
        friction arms sum_j (k_j / k) s_j rho_1j and sum_j (k_j / k) s_j rho_2j, with s_j = +1
        in recess and -1 in approach (the sliding direction in forward rotation);
        rows 3-5: the same for the planet-ring mesh over one mesh cycle (first M + 1 nodes);
        row 6: the cracked tooth's share k_0 / k of the sun-planet mesh force (0 while tooth 0
        is out of mesh).
        With ``stiffness='constant'`` the stiffness rows are the ISO mean (arms unchanged)."""
        t, gs = self.tables, self.params.gear_set
        m = TABLE_NODES_PER_CYCLE
        zs = gs.sun_teeth
        tab = np.zeros((7, zs * m + 1))
        share = np.zeros(zs * m + 1)
        pos = np.arange(zs * m + 1) / m
        k_sum = np.zeros_like(pos)
        a1 = np.zeros_like(pos)
        a2 = np.zeros_like(pos)
        sp, rp = self.sp, self.rp
        for back in range(int(math.ceil(t.contact_ratio_sun_planet)) + 1):
            tooth = np.floor(pos) - back
            xi = pos - tooth
            k_h = t.sun_planet_pair(xi, 0.0)
            k_c = t.sun_planet_pair(xi, crack_depth_m) if crack_depth_m > 0 else k_h
            cracked = np.mod(tooth, zs) == 0
            k_j = np.where(cracked, k_c, k_h)
            share += np.where(cracked, k_j, 0.0)
            rho1 = sp.rho1_at(xi)
            side = np.sign(rho1 - sp.rho1_pitch_m)
            k_sum += k_j
            a1 += k_j * side * rho1
            a2 += k_j * side * sp.rho2(rho1)
        safe = np.where(k_sum > 0, k_sum, 1.0)
        tab[0], tab[1], tab[2] = k_sum, a1 / safe, a2 / safe
        tab[6] = share / safe
        pos_r = np.arange(m + 1) / m
        k_sum = np.zeros_like(pos_r)
        a1 = np.zeros_like(pos_r)
        a2 = np.zeros_like(pos_r)
        for back in range(int(math.ceil(t.contact_ratio_planet_ring)) + 1):
            xi = pos_r + back
            k_j = t.planet_ring_pair(xi)
            rho1 = rp.rho1_at(xi)
            side = np.sign(rho1 - rp.rho1_pitch_m)
            k_sum += k_j
            a1 += k_j * side * rho1
            a2 += k_j * side * rp.rho2(rho1)
        safe = np.where(k_sum > 0, k_sum, 1.0)
        tab[3, : m + 1], tab[4, : m + 1], tab[5, : m + 1] = k_sum, a1 / safe, a2 / safe
        if self.stiffness == "constant":
            tab[0] = self.k_sp_mean
            tab[3, : m + 1] = self.k_rp_mean
        return tab

    def _case_vector(self, case: GearboxCase):
        """Parameter vector, initial state and mesh tables of one case."""
        gs, dl = self.params.gear_set, self.params.drive_line
        if case.crack_depth_m > self.tables.crack_depths_m[-1]:
            raise ValueError(
                f"GearboxCase.crack_depth_m: value {case.crack_depth_m!r} m exceeds the stiffness "
                f"tables' range (max {self.tables.crack_depths_m[-1]!r} m)")
        p = np.zeros(N_PARAMS)
        p[P_RATIO] = gs.ratio
        p[P_ZS], p[P_ZR], p[P_ZP] = gs.sun_teeth, gs.ring_teeth, gs.planet_teeth
        p[P_RBS], p[P_RBP] = self.rbs, self.rbp
        p[P_M] = TABLE_NODES_PER_CYCLE
        p[P_GAMMA] = self.tables.sun_ring_phase
        p[P_B] = 0.5 * gs.backlash_m if self.backlash else 0.0
        p[P_CS], p[P_CR] = self.c_sp, self.c_rp
        p[P_KIN], p[P_CIN] = dl.input_shaft_stiffness_n_m_per_rad, self.c_in
        p[P_KOUT], p[P_COUT] = dl.output_shaft_stiffness_n_m_per_rad, self.c_out
        p[P_TIN] = case.input_torque_nm
        p[P_TIN_AMP] = case.input_torque_amplitude_nm
        p[P_TIN_W] = 2 * math.pi * case.input_torque_frequency_hz
        mu_s, mu_r, wind, tare = self._friction(case)
        p[P_MU_S], p[P_MU_R] = mu_s, mu_r
        p[P_WIND], p[P_TARE], p[P_W0] = wind, tare, self.w0
        p[P_INV_RBS], p[P_INV_RBP] = 1 / self.rbs, 1 / self.rbp
        p[P_ZR_ZP] = gs.ring_teeth / gs.planet_teeth
        p[P_ZS_2PI], p[P_ZR_2PI] = gs.sun_teeth / (2 * math.pi), gs.ring_teeth / (2 * math.pi)
        p[P_INV_ZS], p[P_INV_W0] = 1 / gs.sun_teeth, 1 / self.w0
        p[P_EDGES_S:P_EDGES_S + 4] = _jump_cell_edges(self.tables.contact_ratio_sun_planet)
        p[P_EDGES_R:P_EDGES_R + 4] = _jump_cell_edges(self.tables.contact_ratio_planet_ring)
        p[P_PERIOD] = 2 * math.pi * gs.sun_teeth / gs.ring_teeth
        p[P_QS_GS], p[P_QS_GP] = self.qs_sun_load, self.qs_planet_load
        t_load = case.load_torque_nm if case.load_torque_nm is not None else gs.ratio * case.input_torque_nm
        p[P_TLOAD] = t_load if case.load == "torque" else 0.0
        tab = self.mesh_tables(case.crack_depth_m)

        # static equilibrium start (mean stiffness, lossless), rigid rotation at the set speed
        n = 4 + gs.n_planets
        q0 = np.zeros(n)
        qd0 = np.zeros(n)
        w_c = case.sun_speed_rpm * 2 * math.pi / 60 / gs.ratio
        eta, t_teeth = self._static_efficiency(case, wind, tare)
        f_s = t_teeth / (gs.n_planets * self.rbs)
        b = p[P_B] * np.sign(f_s)
        u_n = f_s / self.k_rp_mean + b
        q0[4:] = u_n
        q0[2] = u_n + f_s / self.k_sp_mean + b
        q0[3] = case.input_torque_nm / dl.input_shaft_stiffness_n_m_per_rad
        q0[1] = gs.ratio * eta * case.input_torque_nm / dl.output_shaft_stiffness_n_m_per_rad
        q0[0] = (case.initial_carrier_angle_rad - q0[1]) % p[P_PERIOD]
        qd0[0] = w_c
        if self.kind == QUASI_STATIC:
            q0 = np.array([q0[0], q0[1], q0[3] + q0[2] / self.rbs])
            qd0 = qd0[:3].copy()
        info = {"mu_sun_planet": mu_s, "mu_planet_ring": mu_r, "windage_coefficient": wind, "tare_torque_nm": tare}
        return p, q0, qd0, tab, info

    def _static_efficiency(self, case: GearboxCase, wind: float, tare: float) -> tuple[float, float]:
        """(efficiency, torque reaching the teeth) of the quasi-static loss model, used to start
        near the lossy steady state; 1 and the input torque when losses are off or the point is
        outside the quasi-static model's range (standstill, reversed power)."""
        from simulator.losses import stage_efficiency

        w_s = case.sun_speed_rpm * 2 * math.pi / 60
        if not self.include_losses or case.input_torque_nm <= 0 or case.sun_speed_rpm <= 0:
            return 1.0, case.input_torque_nm
        try:
            eta = stage_efficiency(self.params, case.input_torque_nm, case.sun_speed_rpm,
                                   case.temperature_c, self.losses).efficiency
        except ValueError:
            return 1.0, case.input_torque_nm
        return eta, case.input_torque_nm - wind * w_s * abs(w_s) - tare

    def minv_for(self, case: GearboxCase) -> np.ndarray:
        """Inverse mass matrix of the model's coordinates for the case's load type."""
        if self.kind == QUASI_STATIC:
            return self.qs_minv_speed if case.load == "speed" else self.qs_minv_torque
        return self.minv_speed if case.load == "speed" else self.minv_torque

    @property
    def in_band_omega_dt(self) -> float:
        """Bound on 2 pi (f_out / 2) dt: 0.5 where free modes lie in the output band (full
        model: RK4 frequency error (omega dt)^4 / 120 = 5e-4), 1.6 where the band holds forced
        response only above the top retained mode (quasi-static model: RK4's quadrature error
        (omega dt)^4 / 2880 = 2e-3 at f_out / 2, 1.4e-4 at f_out / 4, the recorded band's edge
        at the sensors' 2x internal rate)."""
        return 0.5 if self.kind == FULL else 1.6

    @property
    def decimation(self) -> int:
        """Blocks per output sample (``DECIMATION``, ``QS_DECIMATION``)."""
        return DECIMATION if self.kind == FULL else QS_DECIMATION

    def time_grid(self, duration_s: float, sample_rate_hz: float, settle_s: float,
                  step_s: float | None = None):
        """Solver step and output layout: ``steps_per_block`` steps are averaged into one block
        sample at ``decimation`` x the output rate (trapezoidal), and the blocks are decimated
        by ``decimation`` to the output rate (zero-phase FIR, droop equalised); the decimation
        factor is fixed per model so that the output filter does not depend on the step.

        The step obeys omega_max dt <= OMEGA_DT (QS_OMEGA_DT) and, for accuracy inside the output band,
        2 pi (f_out / 2) dt <= ``in_band_omega_dt``, and is shortened to fit an integer number of
        steps per block."""
        if not (duration_s > 0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s: value {duration_s!r} must be > 0")
        if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
            raise ValueError(f"sample_rate_hz: value {sample_rate_hz!r} must be > 0")
        if settle_s < 0:
            raise ValueError(f"settle_s: value {settle_s!r} must be >= 0")
        decimation = self.decimation
        dt, steps_per_block = self.step_layout(sample_rate_hz, decimation, step_s)
        n_out = int(round(duration_s * sample_rate_hz))
        n_settle = int(math.ceil(settle_s * sample_rate_hz))
        return dt, steps_per_block, decimation, (n_out + n_settle) * decimation, n_settle

    def step_layout(self, sample_rate_hz: float, decimation: int, step_s: float | None = None) -> tuple[float, int]:
        """(solver step, steps per block) for blocks at ``decimation`` x ``sample_rate_hz``: the
        largest step within ``step_s`` (default: omega_max dt <= OMEGA_DT / QS_OMEGA_DT and
        2 pi (f_out / 2) dt <= ``in_band_omega_dt``) that fits an integer number of steps per block."""
        if step_s is None:
            step_s = min(self.max_stable_step_s(), self.in_band_omega_dt / (math.pi * sample_rate_hz))
        elif not (step_s > 0 and math.isfinite(step_s)):
            raise ValueError(f"step_s: value {step_s!r} must be > 0")
        steps_per_block = max(1, int(math.ceil(1.0 / (decimation * sample_rate_hz * step_s) - 1e-9)))
        return 1.0 / (sample_rate_hz * decimation * steps_per_block), steps_per_block

    def _result(self, case, decimated, sample_rate_hz, n_settle, dt, info) -> GearboxResult:
        names = CHANNELS + _planet_channels(self.params.gear_set.n_planets)
        data = decimated[:, n_settle:]  # (channel, sample)
        t = np.arange(data.shape[1]) / sample_rate_hz
        freqs = self.frequencies_hz(case.sun_speed_rpm)
        sig = {name: np.ascontiguousarray(data[k]) for k, name in enumerate(names)}
        return GearboxResult(t, sig, sample_rate_hz, case, self.params, dt, freqs["f_mesh_hz"],
                             freqs["f_sp_hz"], info["mu_sun_planet"], info["mu_planet_ring"], info)

    def default_settle_s(self, case: GearboxCase) -> float:
        """Start-up transient to discard: 3 decades of the slowest mode, within [0.02, 1] s."""
        return min(max(self.settling_time_s(case.load), 0.02), 1.0)

    def simulate(self, case: GearboxCase, duration_s: float, sample_rate_hz: float,
                 settle_s: float | None = None, step_s: float | None = None) -> GearboxResult:
        """Simulate ``settle_s`` (discarded start-up transient; default ``default_settle_s``)
        plus ``duration_s`` seconds and return the signals at ``sample_rate_hz``. ``step_s``
        overrides the automatic step (it is still shortened to fit the output grid)."""
        if settle_s is None:
            settle_s = self.default_settle_s(case)
        dt, spb, decimation, n_blocks, n_settle = self.time_grid(duration_s, sample_rate_hz, settle_s, step_s)
        p, q0, qd0, tab, info = self._case_vector(case)
        n_aux = n_channels(self.params.gear_set.n_planets)
        out = np.empty((n_blocks, n_aux))  # every block is written
        psi = np.asarray(self.params.gear_set.planet_angles_rad)
        _INTEGRATORS[self.kind](q0, qd0, start_time_s(n_settle, sample_rate_hz, decimation), dt, n_blocks, spb, p,
                                psi, self.minv_for(case), tab, out)
        if not np.all(np.isfinite(out)):
            raise FloatingPointError(f"gearbox simulation diverged for {case} (step {dt:.3g} s)")
        return self._result(case, decimate_samples(out, decimation, steps_per_block=spb), sample_rate_hz,
                            n_settle, dt, info)


    def integrate_states(self, case: GearboxCase, n_steps: int, step_s: float):
        """State at every step (no averaging, no settle): (time_s, q, qd) in the deviation
        coordinates of the module docstring. For validation and benchmarks."""
        p, q0, qd0, tab, _ = self._case_vector(case)
        psi = np.asarray(self.params.gear_set.planet_angles_rad)
        n_aux = n_channels(self.params.gear_set.n_planets)
        q, qd = _integrate_states(self.kind, q0, qd0, step_s, n_steps, p, psi, self.minv_for(case), tab, n_aux)
        return np.arange(n_steps + 1) * step_s, q, qd

    def first_order_rhs(self, case: GearboxCase):
        """(f, y0): f(t, y) with y = [q, qd], the compiled right-hand side for ODE solvers
        (full model)."""
        if self.kind != FULL:
            raise ValueError("first_order_rhs: the quasi-static model has algebraic coordinates; use fidelity='full'")
        p, q0, qd0, tab, _ = self._case_vector(case)
        psi = np.asarray(self.params.gear_set.planet_angles_rad)
        n_aux = n_channels(self.params.gear_set.n_planets)
        minv = self.minv_for(case)

        def f(t, y):
            return _rhs_first_order(t, y, p, psi, minv, tab, n_aux)

        return f, np.concatenate([q0, qd0])

    def energy_j(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Kinetic + strain energy of states (rows), with the mean (constant) mesh stiffness:
        1/2 qd^T M qd + 1/2 q^T K q (exact for stiffness='constant', no backlash)."""
        k = self.stiffness_matrix(self.k_sp_mean, self.k_rp_mean)
        kin = 0.5 * np.einsum("ti,ij,tj->t", qd, self.mass_matrix, qd)
        pot = 0.5 * np.einsum("ti,ij,tj->t", q, k, q)
        return kin + pot


def start_time_s(n_settle: int, sample_rate_hz: float, decimation: int) -> float:
    """Time of the first step such that output sample k, the decimated average of the block
    that starts at (n_settle + k) / f_out on the step grid, is centred on k / f_out: the
    settle time and half a block before zero."""
    return -(n_settle + 0.5 / decimation) / sample_rate_hz


def simulate_gearbox(params: GearboxParameters, case: GearboxCase, duration_s: float,
                     sample_rate_hz: float, **options) -> GearboxResult:
    """Simulate one operating point (see ``GearboxModel`` for the options)."""
    sim_keys = {"settle_s", "step_s"}
    sim = {k: options.pop(k) for k in list(options) if k in sim_keys}
    return GearboxModel(params, **options).simulate(case, duration_s, sample_rate_hz, **sim)


def simulate_gearbox_batch(model: GearboxModel, cases: Sequence[GearboxCase], duration_s: float,
                           sample_rate_hz: float, settle_s: float | None = None, step_s: float | None = None,
                           parallel: bool = True) -> list[GearboxResult]:
    """Many independent cases of one model (same duration and rate), on all cores with
    ``parallel``; each case's arithmetic is identical to a serial run (bit-identical)."""
    if not cases:
        return []
    loads = {c.load for c in cases}
    if len(loads) != 1:
        raise ValueError("cases: a batch must use one load type ('speed' or 'torque')")
    if settle_s is None:
        settle_s = max(model.default_settle_s(c) for c in cases)
    dt, spb, decimation, n_blocks, n_settle = model.time_grid(duration_s, sample_rate_hz, settle_s, step_s)
    vecs = [model._case_vector(c) for c in cases]
    ps = np.stack([v[0] for v in vecs])
    q0s = np.stack([v[1] for v in vecs])
    qd0s = np.stack([v[2] for v in vecs])
    tabs = np.stack([v[3] for v in vecs])
    n_aux = n_channels(model.params.gear_set.n_planets)
    n_samples = (n_blocks + decimation - 1) // decimation
    outs = np.zeros((len(cases), n_aux, n_samples))
    psi = np.asarray(model.params.gear_set.planet_angles_rad)
    minv = model.minv_for(cases[0])
    t0 = start_time_s(n_settle, sample_rate_hz, decimation)
    if parallel:
        _integrate_batch(model.kind, q0s, qd0s, t0, dt, n_blocks, spb, ps, psi, minv, tabs,
                         block_decimation_filter(decimation, spb), decimation, outs)
    else:
        for i in range(len(cases)):
            blocks = np.zeros((n_blocks, n_aux))
            _INTEGRATORS[model.kind](q0s[i], qd0s[i], t0, dt, n_blocks, spb, ps[i], psi, minv, tabs[i], blocks)
            outs[i] = decimate_samples(blocks, decimation, steps_per_block=spb)
    return [model._result(c, outs[i], sample_rate_hz, n_settle, dt, vecs[i][4]) for i, c in enumerate(cases)]



