"""Flapping fins, cycle-averaged: prescribed kinematics and Garrick's mean thrust.

The caudal fin and the dorsal (and heave) fin pairs are rigid heave-pitch foils (the geometry,
signs and LTI model are in :mod:`bauv_env.foil`; the time-resolved loads in
:mod:`bauv_env.flapping`). What is here:

* :class:`FlappingKinematics` -- prescribed harmonic motion. The fins are always driven by
  prescribed kinematics (a servo tracks h(t), alpha(t)), never by a constant open-loop force:
  the open-loop foil has a double zero eigenvalue and drifts (docs/model.md §6.4).
* :func:`foil_performance` -- Garrick's (1936) cycle-mean thrust from phasors, the drive
  force and torque by inverse dynamics, the mean power, efficiency, C_X, C_P, Strouhal number.
* :func:`pure_heave_gain`, :func:`pure_heave_thrust`, :func:`heave_amplitude_for_thrust` --
  the closed form for pure heave, T = pi rho b s_p omega^2 h0^2 |C(k)|^2, vectorised (the
  linear fins, ``"fins-linear"``, size their strokes with it).
* :func:`dorsal_stroke`, :func:`pair_mean_force`, :func:`pair_mean_moment` -- the dorsal pair
  (paper eqs. 3-4) and its horizontal copy, the heave pair (docs/model.md §7.2).

Kinematics convention
---------------------
h(t) = h0 sin(omega t) and alpha(t) = alpha0 sin(omega t + phi), as the paper's eq. 3. A
harmonic signal x(t) = Im(x_hat e^(i omega t)) has the phasor x_hat (h_hat = h0,
alpha_hat = alpha0 e^(i phi)); the mean of a product of two of them over a cycle is
Re(x_hat conj(y_hat)) / 2. With h positive down, feathering (the pitch reducing the angle of
attack that the heave velocity makes) needs phi near -pi/2: pitch lags heave by a quarter cycle.

Dorsal fins: modelling choice [A]
---------------------------------
The paper gives the dorsal stroke (eqs. 3-4: sway s(t) = s0 sin(omega t), yaw
y(t) = y0 cos(omega t), i.e. phase a = pi/2, f <= 6 Hz) and says the pair makes the side force
F_f and the yaw moment N_f, but not how. Here each dorsal fin is the same kind of flapping foil
as the caudal fin (dorsal geometry, Theodorsen + Garrick strip theory): the fin's sway is its
heave and its yaw its pitch. A flapping foil's mean force is a thrust along its chord; the
pair's mean force is taken to be *vectored* (the stroke plane turned, as rowing pectoral fins
do) so that

* the common-mode (sway) component of the stroke, the same on both fins, makes the side force
  F_f = n_fins T_bar (:func:`pair_mean_force`), and
* the differential (yaw) component, opposite on the two fins, makes a differential force
  dF = F_1 - F_2 = n_fins T_bar at the lever arm ``DorsalFinParams.yaw_lever_arm``, so
  N_f = yaw_lever_arm n_fins T_bar (:func:`pair_mean_moment`).

In the linear modes (``"fins-linear"``) the two components are treated as independent strokes
(their cross terms are neglected); the default fins allocate one vectored stroke per fin
jointly (:func:`bauv_env.fin_actuators.channel_targets`, docs/model.md §7.2). The oscillating
lateral lift of the fins (zero mean) is not applied to the hull. The heave pair is a copy of
the dorsal pair mounted horizontally, making tau_Z = n_fins T_bar the same way.

Profile drag (1/2 rho U^2 S C_D0, docs/model.md §7.4) is not added to the hull: the hull's
calibrated drag (docs/model.md §3.4) is a whole-vehicle figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .foil import FinGeometry, check_fin
from .params import DorsalFinParams
from .theodorsen import theodorsen
from .validation import real

__all__ = [
    "FlappingKinematics",
    "FoilPerformance",
    "check_flapping",
    "foil_performance",
    "garrick_phasors",
    "pure_heave_gain",
    "pure_heave_thrust",
    "heave_amplitude_for_thrust",
    "dorsal_stroke",
    "pair_mean_force",
    "pair_mean_moment",
]


# ----------------------------------------------------------------------------- kinematics


@dataclass(frozen=True)
class FlappingKinematics:
    """Prescribed harmonic flapping: h = h0 sin(omega t), alpha = alpha0 sin(omega t + phi).

    Attributes
    ----------
    heave_amplitude : float
        h0, m (>= 0), heave positive down (Theodorsen). The paper's A0 = 2 h0.
    pitch_amplitude : float
        alpha0, rad (>= 0), nose-up positive.
    pitch_phase : float
        phi, rad: the phase of the pitch relative to the heave (-pi/2 feathers).
    frequency : float
        f, Hz (>= 0; 0 is a steady, non-flapping foil). Functions that take a fin check
        f <= params.f_max.
    """

    heave_amplitude: float = 0.0  # m
    pitch_amplitude: float = 0.0  # rad
    pitch_phase: float = 0.0  # rad
    frequency: float = 0.0  # Hz

    def __post_init__(self):
        for name in ("heave_amplitude", "pitch_amplitude", "pitch_phase", "frequency"):
            value = real(
                f"FlappingKinematics.{name}", getattr(self, name), nonneg=name != "pitch_phase"
            )
            object.__setattr__(self, name, value)

    @property
    def omega(self) -> float:
        """Angular frequency 2 pi f, rad/s."""
        return 2.0 * math.pi * self.frequency

    @property
    def heave_phasor(self) -> complex:
        """h_hat, m (real: the heave is the phase reference)."""
        return complex(self.heave_amplitude)

    @property
    def pitch_phasor(self) -> complex:
        """alpha_hat = alpha0 e^(i phi), rad."""
        return self.pitch_amplitude * complex(
            math.cos(self.pitch_phase), math.sin(self.pitch_phase)
        )

    def check_fin(self, params: FinGeometry) -> None:
        """Raise ValueError if the frequency exceeds the fin's f_max (Hz)."""
        if self.frequency > params.f_max:
            raise ValueError(
                f"FlappingKinematics.frequency = {self.frequency!r} Hz exceeds the fin's "
                f"f_max = {params.f_max!r} Hz ({type(params).__name__})"
            )

    def motion(self, t):
        """h, h', h'', alpha, alpha', alpha'' at times ``t`` (s): m, m/s, m/s^2, rad, rad/s..."""
        t = np.asarray(t, dtype=float)
        w = self.omega
        ph = w * t
        pa = ph + self.pitch_phase
        h0, a0 = self.heave_amplitude, self.pitch_amplitude
        sh, ch = np.sin(ph), np.cos(ph)
        sa, ca = np.sin(pa), np.cos(pa)
        return (
            h0 * sh,
            h0 * w * ch,
            -h0 * w * w * sh,
            a0 * sa,
            a0 * w * ca,
            -a0 * w * w * sa,
        )


def check_flapping(params, rho, inflow_speed, kinematics) -> tuple[float, float]:
    """Check the inputs of a foil driven by prescribed kinematics; returns (rho, U)."""
    check_fin(params)
    rho = real("rho", rho, positive=True)
    u = real("inflow_speed", inflow_speed, positive=True)
    if not isinstance(kinematics, FlappingKinematics):
        raise TypeError(f"kinematics must be FlappingKinematics, got {type(kinematics).__name__}")
    kinematics.check_fin(params)
    return rho, u


def dorsal_stroke(
    params: DorsalFinParams,
    sway_amplitude: float,
    yaw_amplitude: float,
    frequency: float,
    phase: float | None = None,
) -> FlappingKinematics:
    """The paper's dorsal-fin stroke (eqs. 3-4) as foil kinematics.

    s(t) = s0 sin(omega t) is the fin's heave and y(t) = y0 sin(omega t + a) its pitch.

    Parameters
    ----------
    params : DorsalFinParams
        The fin (f_max = 6 Hz; ``params.phase`` = a = pi/2 is the default phase).
    sway_amplitude : float
        s0, m (>= 0).
    yaw_amplitude : float
        y0, rad (>= 0), the fin's yaw angle amplitude about its pivot.
    frequency : float
        f = omega_s / (2 pi), Hz, in [0, f_max].
    phase : float, optional
        a, rad; defaults to ``params.phase``.

    Returns
    -------
    FlappingKinematics
        heave = s0, pitch = y0, and pitch_phase = -a.

    Notes
    -----
    [A] The paper does not state the sign of y. With Theodorsen's signs (h down, alpha nose-up)
    the pitch must lag the heave by a quarter cycle to feather and make thrust (see the module
    docstring), so the paper's y, which leads s by a = pi/2 (eq. 4, y = y0 cos omega t), is
    read as the feathering pitch measured with the opposite sign: pitch_phase = -a.
    """
    if not isinstance(params, DorsalFinParams):
        raise TypeError(f"params must be DorsalFinParams, got {type(params).__name__}")
    a = params.phase if phase is None else real("phase", phase)
    kin = FlappingKinematics(
        heave_amplitude=sway_amplitude,
        pitch_amplitude=yaw_amplitude,
        pitch_phase=-a,
        frequency=frequency,
    )
    kin.check_fin(params)
    return kin


# ----------------------------------------------------------------------------- Garrick


@dataclass(frozen=True)
class FoilPerformance:
    """Cycle-mean performance of a flapping foil (Garrick 1936, strip theory x span).

    Attributes
    ----------
    thrust : float
        T_bar, N (negative = drag).
    power : float
        P_bar, W: mean power the drive supplies to flap the foil.
    efficiency : float
        eta = T_bar U / P_bar = C_X / C_P (paper eq. 2); nan when P_bar = 0 (no flapping).
    thrust_coefficient : float
        C_X = T_bar / (1/2 rho U^2 A), paper eq. 1, with A the *planform* area c s_p
        (0.0366 m^2 for the caudal fin; Table 1's 0.0757 m^2 is about the wetted area,
        docs/model.md §6.6 and §12).
    power_coefficient : float
        C_P = P_bar / (1/2 rho U^3 A), same area.
    strouhal : float
        St = f A0 / U = 2 h0 f / U (paper §2.2.1, A0 the double amplitude).
    reduced_frequency : float
        k = omega b / U.
    theodorsen : complex
        C(k), exact.
    drive_force : complex
        F_h phasor, N (|drive_force| is the heave-force amplitude).
    drive_torque : complex
        tau_alpha phasor, N m.
    lift : complex
        Lift phasor of the whole fin (s_p L), N, positive up.
    effective_aoa : float
        Quasi-steady angle-of-attack amplitude at the three-quarter chord, |Q_hat| / U, rad.
    """

    thrust: float
    power: float
    efficiency: float
    thrust_coefficient: float
    power_coefficient: float
    strouhal: float
    reduced_frequency: float
    theodorsen: complex
    drive_force: complex
    drive_torque: complex
    lift: complex
    effective_aoa: float


def _phasor_mean(x, y):
    """Cycle mean of the product of two harmonic signals, Re(x conj(y)) / 2."""
    return 0.5 * (x * np.conj(y)).real


def garrick_phasors(params: FinGeometry, rho, u, omega, h, al, c, *, mean=_phasor_mean):
    """Garrick's loads of a foil in harmonic heave and pitch, on phasors; any broadcast shape.

    The one implementation of the per-unit-span formulas of :func:`foil_performance` (which
    calls it) and of the constrained kinematics solver (:mod:`bauv_env.fin_kinematics`, on
    whole grids of kinematics and speeds). ``h``, ``al`` are the heave (m) and pitch (rad)
    phasors, ``c`` = C(k) at k = omega b / u, ``u`` the inflow (m/s), ``omega`` rad/s.

    Returns a dict of arrays: ``downwash`` Q_hat (m/s, three-quarter chord), ``lift`` s_p L_hat
    (N), ``moment`` s_p M_hat about the pivot (N m), ``drive_force`` F_hat (N),
    ``drive_torque`` tau_hat (N m), ``thrust`` T_bar (N) and ``power`` P_bar (W).
    """
    b, a, sp = params.semichord, params.pivot, params.span
    pr = math.pi * rho
    iw = 1j * omega
    hd, hdd = iw * h, iw * iw * h
    ad, add = iw * al, iw * iw * al
    q = hd + u * al + b * (0.5 - a) * ad
    cq = c * q
    lift = pr * b**2 * (hdd + u * ad - b * a * add) + 2.0 * pr * u * b * cq
    moment = (
        pr * b**2 * (b * a * hdd - u * b * (0.5 - a) * ad - b**2 * (0.125 + a * a) * add)
        + 2.0 * pr * u * b**2 * (a + 0.5) * cq
    )
    sigma = (math.sqrt(2.0) / 2.0) * (2.0 * cq - b * ad)
    thrust = sp * (pr * b * mean(sigma, sigma) - mean(al, lift))
    s_a = params.static_moment
    force = params.mass * hdd + s_a * add + sp * lift
    torque = s_a * hdd + params.inertia * add - sp * moment
    power = mean(force, hd) + mean(torque, ad)
    return {
        "downwash": q,
        "lift": sp * lift,
        "moment": sp * moment,
        "drive_force": force,
        "drive_torque": torque,
        "thrust": thrust,
        "power": power,
    }


def foil_performance(
    params: FinGeometry,
    rho: float,
    inflow_speed: float,
    kinematics: FlappingKinematics,
    *,
    theodorsen_function=theodorsen,
) -> FoilPerformance:
    """Garrick's cycle-mean thrust, drive loads, power and efficiency from phasors.

    Per unit span (docs/model.md §6.1, §6.5), with Q = h' + U alpha + b (1/2 - a_T) alpha':

    * L = pi rho b^2 (h'' + U alpha' - b a_T alpha'') + 2 pi rho U b C Q,
    * sigma = (sqrt 2 / 2) (2 C Q - b alpha'),
    * T_bar = s_p [pi rho b |sigma_hat|^2 / 2 - Re(alpha_hat conj(L_hat)) / 2].

    The drive loads follow by inverse dynamics of the structure equations, and
    P_bar = Re(F_hat conj(h'_hat) + tau_hat conj(alpha'_hat)) / 2.

    Parameters
    ----------
    params : CaudalFinParams or DorsalFinParams
        Fin geometry and structure.
    rho : float
        Water density, kg/m^3 (> 0).
    inflow_speed : float
        U, m/s (> 0).
    kinematics : FlappingKinematics
        The prescribed motion (frequency <= params.f_max). Frequency 0 is a steady foil: the
        signals are then the constants Im(phasor) and the cycle mean is their product.
    theodorsen_function : callable, optional
        k -> C(k); the exact :func:`bauv_env.theodorsen.theodorsen` by default. Passing
        :func:`bauv_env.theodorsen.theodorsen_approx` gives the mean of the time-domain model
        (:func:`bauv_env.flapping.simulate_flapping`) exactly, which is how the two are
        cross-checked.

    Returns
    -------
    FoilPerformance
        At h0 = 0.05 m pure heave, 5.27 Hz, U = 2.57 m/s, rho = 1025 the caudal fin makes
        T_bar = 48.21 N (docs/model.md §6.5).
    """
    rho, u = check_flapping(params, rho, inflow_speed, kinematics)
    b = params.semichord
    w = kinematics.omega
    k = w * b / u
    c = complex(theodorsen_function(k))
    h, al = kinematics.heave_phasor, kinematics.pitch_phasor
    if w == 0.0:
        # Steady foil: the motion is the constant Im(phasor) (sin convention), and the mean of a
        # product of constants is the product, not half the real part of phasors.
        h, al = complex(h.imag), complex(al.imag)

        def mean(x, y):
            return (x * y).real

    else:

        def mean(x, y):
            return 0.5 * (x * y.conjugate()).real

    g = garrick_phasors(params, rho, u, w, h, al, c, mean=mean)
    q, lift, thrust, force, torque, power = (
        g["downwash"],
        g["lift"],
        g["thrust"],
        g["drive_force"],
        g["drive_torque"],
        g["power"],
    )
    area = params.planform_area
    efficiency = thrust * u / power if power != 0.0 else float("nan")
    return FoilPerformance(
        thrust=float(thrust),
        power=float(power),
        efficiency=float(efficiency),
        thrust_coefficient=float(thrust / (0.5 * rho * u**2 * area)),
        power_coefficient=float(power / (0.5 * rho * u**3 * area)),
        strouhal=2.0 * kinematics.heave_amplitude * kinematics.frequency / u,
        reduced_frequency=float(k),
        theodorsen=complex(c),
        drive_force=complex(force),
        drive_torque=complex(torque),
        lift=complex(lift),
        effective_aoa=float(abs(q) / u),
    )


def _array_nonneg(x, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real number or array of them, got {x!r}") from exc
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be finite and >= 0, got {x!r}")
    return arr


def pure_heave_gain(params: FinGeometry, rho, inflow_speed, frequency) -> np.ndarray:
    """Garrick's pure-heave thrust per m^2 of heave amplitude, pi rho b s_p omega^2 |C(k)|^2.

    The one implementation of the closed form: :func:`pure_heave_thrust` and
    :func:`heave_amplitude_for_thrust` scale it, and the linear fin actuators size their
    strokes with it (:class:`bauv_env.fin_linear_actuators.LinearFinActuator`).

    Parameters
    ----------
    params : CaudalFinParams or DorsalFinParams
        The fin.
    rho : float
        Water density, kg/m^3 (> 0).
    inflow_speed, frequency : float or array_like
        U (m/s, > 0) and f (Hz, in [0, f_max]); broadcast together.

    Returns
    -------
    numpy.ndarray
        N/m^2 (k = omega b / U, C the exact Theodorsen function).
    """
    check_fin(params)
    rho = real("rho", rho, positive=True)
    u = _array_nonneg(inflow_speed, "inflow_speed")
    if np.any(u <= 0):
        raise ValueError(f"inflow_speed must be > 0, got {inflow_speed!r}")
    f = _array_nonneg(frequency, "frequency")
    if np.any(f > params.f_max):
        raise ValueError(
            f"frequency must be <= the fin's f_max = {params.f_max!r} Hz, got {frequency!r}"
        )
    w = 2.0 * math.pi * f
    b = params.semichord
    c = theodorsen(w * b / u)
    return math.pi * rho * b * params.span * w**2 * np.abs(c) ** 2


def pure_heave_thrust(params: FinGeometry, rho, inflow_speed, frequency, heave_amplitude):
    """Garrick's mean thrust of one fin in pure heave, T = pi rho b s_p omega^2 h0^2 |C(k)|^2.

    Parameters
    ----------
    params : CaudalFinParams or DorsalFinParams
        The fin.
    rho : float
        Water density, kg/m^3.
    inflow_speed, frequency, heave_amplitude : float or array_like
        U (m/s, > 0), f (Hz, <= f_max) and h0 (m, >= 0); broadcast together.

    Returns
    -------
    numpy.ndarray
        T_bar, N. Thrust depends on the motion through (f h0)^2 and on U only through
        k = omega b / U; as U -> 0 (k -> inf, C -> 1/2) it stays finite (static thrust).
    """
    h0 = _array_nonneg(heave_amplitude, "heave_amplitude")
    return pure_heave_gain(params, rho, inflow_speed, frequency) * h0**2


def heave_amplitude_for_thrust(params: FinGeometry, rho, inflow_speed, frequency, thrust):
    """The pure-heave amplitude h0 (m) that makes mean thrust ``thrust`` (N, >= 0).

    The inverse of :func:`pure_heave_thrust`: h0 = sqrt(T / (pi rho b s_p omega^2 |C|^2)).
    For the caudal fin at 5.27 Hz and U = 2.57 m/s, 100 N needs h0 = 0.0720 m (St = 0.295).
    """
    t = _array_nonneg(thrust, "thrust")
    gain = pure_heave_gain(params, rho, inflow_speed, frequency)
    if np.any(gain <= 0):
        raise ValueError(f"frequency must be > 0 to make thrust, got {frequency!r}")
    return np.sqrt(t / gain)


def pair_mean_force(
    params: DorsalFinParams, rho: float, inflow_speed: float, stroke: FlappingKinematics
) -> float:
    """Side force F_f (N) of the dorsal pair's common-mode stroke: n_fins T_bar ([A], module doc).

    The same function gives the heave pair's tau_Z (a horizontal copy, docs/model.md §7.2).
    """
    if not isinstance(params, DorsalFinParams):
        raise TypeError(f"params must be DorsalFinParams, got {type(params).__name__}")
    return params.n_fins * foil_performance(params, rho, inflow_speed, stroke).thrust


def pair_mean_moment(
    params: DorsalFinParams, rho: float, inflow_speed: float, stroke: FlappingKinematics
) -> float:
    """Yaw moment N_f (N m) of the pair's differential stroke ([A], module docstring).

    Each fin's mean force T_bar points opposite to the other's, so the differential force is
    n_fins T_bar and N_f = yaw_lever_arm n_fins T_bar.
    """
    force = pair_mean_force(params, rho, inflow_speed, stroke)  # validates params first
    return params.yaw_lever_arm * force
