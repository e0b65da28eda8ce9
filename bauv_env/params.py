"""Frozen physical and simulation parameters of the BAUV.

Every field carries its unit and source. Sources:

* "Table N": the paper (docs/model.md §1.1), Tables 1-6.
* "docs/model.md §x": the repository's model specification, which states every value with its
  source and resolves the paper's garbles (its §12); its departures from the paper are its §11.
* "[A]": an assumption of this project (the paper gives no value); each one says why.

Derived quantities (mass matrix, damping, fin areas) are computed by functions and properties,
never stored as dataclass defaults, so they cannot drift from the numbers they come from.

Conventions (stated once for the whole package): SI units, NED earth frame (z points down),
SNAME names; body axes at the centre of buoyancy; 4 DOF surge u, sway v, heave w, yaw r;
roll and pitch neglected; neutrally buoyant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .validation import integer, real

__all__ = [
    "HullParams",
    "CaudalFinParams",
    "DorsalFinParams",
    "CurrentParams",
    "SimParams",
    "CAPACITIES",
    "mass_matrix",
    "damping_linear",
]


def _check(obj, name, **bounds) -> None:
    """:func:`bauv_env.validation.real` on the field ``name`` of the frozen dataclass ``obj``
    (named ``Class.field`` in the message); stores the checked float."""
    value = real(f"{type(obj).__name__}.{name}", getattr(obj, name), **bounds)
    object.__setattr__(obj, name, value)


def _check_fields(obj, *, skip=(), **bounds_by_name) -> None:
    """Check every field of ``obj`` but ``skip`` (finite reals), with the bounds given for some."""
    for f in fields(obj):
        if f.name not in skip:
            _check(obj, f.name, **bounds_by_name.get(f.name, {}))


_POSITIVE = {"positive": True}
_NONNEG = {"nonneg": True}
# a_T, semichords aft of mid-chord: the pivot lies on the chord
_PIVOT = {"low": -1.0, "high": 1.0, "why": "semichords aft of mid-chord"}
# the limits of the constrained fin kinematics (all > 0)
_LIMITS = (
    "alpha_max",
    "drive_force_max",
    "drive_moment_max",
    "stroke_ratio",
    "pitch_amplitude_max",
    "strouhal_max",
    "handover_inflow",
)


@dataclass(frozen=True)
class HullParams:
    """Gertler-hull rigid body and hydrodynamic derivatives (dimensional, kg and s)."""

    m: float = 320.0  # kg, paper Fig. 3 ("Mass: 320 Kg")
    I_x: float = 8.8  # kg m^2, Table 6 (unused in 4 DOF; kept for the docs/model.md §3.5 check)
    I_z: float = 76.8  # kg m^2, Table 6
    x_g: float = 0.075  # m, centre of gravity ahead of the CO, paper §2.4.3
    X_u: float = -11.91  # kg/s, Table 6 (surge linear damping)
    X_udot: float = -81.81  # kg, Table 6 (surge added mass)
    Y_v: float = -32.05  # kg/s, Table 6 (sway linear damping)
    Y_vdot: float = -235.62  # kg, Table 6 (sway added mass)
    N_r: float = -83.23  # kg m^2/s, Table 6 (yaw damping; dot lost in OCR, docs/model.md §12)
    N_rdot: float = -49.55  # kg m^2, Table 6 (yaw added inertia)
    # [A] docs/model.md §3.4: calibrated so that tau_X = 100 N gives the paper's 2.57 m/s cruise
    # (the linear X_u alone would give 8.40 m/s). Set to 0 for the purely linear surge.
    X_uu: float = -10.506  # kg/m
    # [A] docs/model.md §3.5: heave by hull axisymmetry (Gertler hull, I_y = I_z in Table 6);
    # the paper has no heave model.
    Z_w: float = -32.05  # kg/s, = Y_v
    Z_wdot: float = -235.62  # kg, = Y_vdot
    # [A] docs/model.md §3.7: Y_rdot = N_vdot = Y_r = N_v = 0 (not in Table 6).
    rho: float = 1025.0  # kg/m^3, [A] sea water (the paper gives no density)

    def __post_init__(self):
        dissipates = {"high": 0.0, "why": "damping dissipates"}
        adds_inertia = {"high": 0.0, "why": "added mass adds inertia"}
        _check_fields(
            self,
            m=_POSITIVE,
            I_z=_POSITIVE,
            rho=_POSITIVE,
            **dict.fromkeys(("X_u", "Y_v", "N_r", "Z_w", "X_uu"), dissipates),
            **dict.fromkeys(("X_udot", "Y_vdot", "N_rdot", "Z_wdot"), adds_inertia),
        )
        if self.X_u == 0 and self.X_uu == 0:
            raise ValueError("HullParams: X_u and X_uu are both 0; surge would be undamped")
        # The sway-yaw block of the mass matrix is positive definite iff
        # (m x_g)^2 < (m - Y_vdot)(I_z - N_rdot); compared as square roots, which cannot
        # overflow (a huge m would make the square an OverflowError, or an inf that blames x_g).
        coupling = abs(self.m * self.x_g)
        bound = math.sqrt(self.m - self.Y_vdot) * math.sqrt(self.I_z - self.N_rdot)
        if not coupling < bound:
            raise ValueError(
                f"HullParams.m = {self.m!r} and x_g = {self.x_g!r} make the sway-yaw mass matrix "
                f"singular: |m x_g| = {coupling:.4g} must be < sqrt((m - Y_vdot)(I_z - N_rdot)) "
                f"= {bound:.4g}"
            )


class _FoilGeometry:
    """Quantities derived from a fin's fields (chord, span, mass, f_max, amplitude_lag_cycles),
    shared by the caudal fin and the dorsal/heave fins."""

    @property
    def semichord(self) -> float:
        """b = c/2 in m (the paper's "a")."""
        return 0.5 * self.chord

    @property
    def inertia(self) -> float:
        """I_alpha = m_f c^2 / 12 about the pivot, kg m^2 ([A] docs/model.md §6.6)."""
        return self.mass * self.chord**2 / 12.0

    @property
    def planform_area(self) -> float:
        """Chord times span of one fin, m^2 (Table 1's 0.0757 m^2 for the caudal fin is about
        its wetted area, docs/model.md §6.6 and §12)."""
        return self.chord * self.span

    @property
    def amplitude_time_constant(self) -> float:
        """T_a = amplitude_lag_cycles / f_max, s: lag of the flapping amplitude
        ([A] docs/model.md §7.4; 0.190 s caudal, 0.167 s dorsal by default)."""
        return self.amplitude_lag_cycles / self.f_max


@dataclass(frozen=True)
class CaudalFinParams(_FoilGeometry):
    """NACA 63-015A caudal flapping foil (Table 1), its assumed structure (docs/model.md §6.6)."""

    chord: float = 0.16  # m, Table 1
    span: float = 0.2285  # m, Table 1 ("Breadth")
    thickness: float = 0.03427  # m, Table 1 (15 % of the span, docs/model.md §12; unused)
    f_max: float = 5.27  # Hz, Table 1 (maximum flapping frequency)
    # [A] docs/model.md §6.6: foil mass and inertia are not in the paper; a roughly neutrally
    # buoyant solid 63-015 section.
    mass: float = 0.6  # kg
    # [A] docs/model.md §6.6: pivot at the quarter chord, in semichords aft of mid-chord.
    pivot: float = -0.5  # a_T, dimensionless
    # [A] docs/model.md §6.6: drive-inertia offset S_alpha (foil CG at the pivot).
    static_moment: float = 0.0  # kg m
    # [A] docs/model.md §6.3, §11 (D12): the Theodorsen theory is invalid at very large k;
    # below this inflow speed the linear fins ("fins-linear") see this speed. The default fins
    # hand over to a quasi-steady model instead (handover_inflow).
    min_inflow: float = 0.3  # m/s
    # [A] Reverse thrust as a fraction of the forward capacity. A caudal fin reverses its
    # thrust by vectoring its stroke (reversing the pitch-heave phase, as backing fish and
    # fin-driven robots do); the paper's linear plant and PID assume a symmetric tau_X, and
    # every default task (the figure-eight is flown at fixed heading) needs braking and
    # backing. 0.0 gives a fin that can only push forward.
    reverse_thrust_ratio: float = 1.0
    # [A] docs/model.md §7.4 (actuator lag T_a ~ 0.2 s, about one 5.27 Hz cycle): the flapping
    # amplitude follows its command with a first-order lag of this many flapping periods,
    # T_a = amplitude_lag_cycles / f_max (0.190 s by default).
    amplitude_lag_cycles: float = 1.0  # cycles
    # -- Limits of the constrained ("fins") kinematics, bauv_env/fin_kinematics.py.
    # Stall limit on the peak effective angle of attack, rad: 20 deg. Anderson et al., J. Fluid
    # Mech. 360 (1998) 41-72, high-efficiency thrust at maximum angles of attack of 15-25 deg;
    # Read, Hover & Triantafyllou, J. Fluids Struct. 17 (2003) 163-183, thrust coefficient
    # rising with alpha_max up to 20-30 deg. Both at Re = 4e4 with NACA 0012 foils.
    alpha_max: float = 0.3490658503988659  # rad (20 deg)
    # Heave drive force and pitch moment the actuators can apply, paper eq. 16 (F_a, tau_a).
    drive_force_max: float = 127.0  # N
    drive_moment_max: float = 10.16  # N m
    # [A] Heave stroke limit h0_max / c: the h0/c = 0.75 of both experiments above (the range
    # where their alpha and St limits are measured); 0.12 m for this fin.
    stroke_ratio: float = 0.75  # h0_max / chord
    # [A] Pitch amplitude limit, rad: 45 deg keeps the small-angle theory within 10 %
    # (sin 45 deg = 0.90 x 45 deg in rad) and inside the experiments' pitch range.
    pitch_amplitude_max: float = 0.7853981633974483  # rad (45 deg)
    # Strouhal number limit 2 f h0 / U: Read et al. (2003) measured high-thrust operation up
    # to St ~ 0.6; above it Garrick's thrust is not backed by data.
    strouhal_max: float = 0.6
    # Inflow speed below which the capacity is the nonlinear quasi-steady model's
    # (bauv_env/fin_quasi_steady.py) instead of Garrick's (docs/model.md §7.7: k ~ 0.8-0.9 and
    # St ~ 0.4 there, inside Garrick's range; computed: caudal 36.0 N QS with kappa = 1 vs
    # 45.5 N Garrick at 2 m/s). The QS lift-slope factor kappa is calibrated there for continuity.
    handover_inflow: float = 2.0  # m/s
    # Zero-lift profile drag coefficient of the section, on the planform area: 0.02, the order
    # of the minimum drag of 12-15 %-thick symmetric sections at Re ~ 1e5-5e5 (Sheldahl &
    # Klimas, SAND80-2114, 1981). The quasi-steady regime's drag along the local flow
    # (bauv_env/fin_quasi_steady.py); docs/model.md §7.7 says why the hull does not add it.
    profile_drag_coefficient: float = 0.02

    def __post_init__(self):
        positive = ("chord", "span", "thickness", "f_max", "mass", "min_inflow", *_LIMITS)
        _check_fields(
            self,
            **dict.fromkeys((*positive, "amplitude_lag_cycles"), _POSITIVE),
            pivot=_PIVOT,
            profile_drag_coefficient=_NONNEG,
            reverse_thrust_ratio={"low": 0.0, "high": 1.0, "why": "of the forward capacity"},
        )


@dataclass(frozen=True)
class DorsalFinParams(_FoilGeometry):
    """One dorsal fin of the pair (Table 3); the heave pair is a copy (docs/model.md §7.2)."""

    chord: float = 0.0796  # m, Table 3
    span: float = 0.1592  # m, Table 3 ("Breadth")
    thickness: float = 9.5588e-3  # m, Table 3 (12 % of chord; unused)
    f_max: float = 6.0  # Hz, Table 3
    n_fins: int = 2  # a pair, paper §2.3
    # Phase between yaw and sway of the fin, rad, paper eqs. 3-4 (a = pi/2 in all experiments).
    phase: float = math.pi / 2
    # [A] Lever arm that turns the pair's differential stroke into a yaw moment, m: the fins'
    # spanwise centre of pressure sits about one span from the hull axis. With the paper's
    # 1 N m limit this is a 6.3 N differential force.
    yaw_lever_arm: float = 0.1592  # m
    min_inflow: float = 0.3  # m/s, as CaudalFinParams.min_inflow
    # [A] Structure of one fin for the Theodorsen foil model (fins.py), not in the paper:
    # the caudal fin's 0.6 kg scaled by chord^2 x span x thickness ratio (12 % vs 15 %),
    # 0.6 * (0.0796/0.16)^2 * (0.1592/0.2285) * (0.12/0.15) = 0.083 kg.
    mass: float = 0.083  # kg
    pivot: float = -0.5  # a_T, semichords aft of mid-chord (quarter chord, as the caudal fin)
    static_moment: float = 0.0  # kg m, S_alpha (CG at the pivot, as the caudal fin)
    amplitude_lag_cycles: float = 1.0  # cycles, as CaudalFinParams.amplitude_lag_cycles
    # -- Limits of the constrained ("fins") kinematics, as CaudalFinParams (same sources).
    alpha_max: float = 0.3490658503988659  # rad (20 deg)
    # [A] The paper gives no dorsal actuator; its caudal F_a and tau_a scaled by geometry:
    # force with the planform area (0.34661 x 127 N), moment with area x chord
    # (0.17244 x 10.16 N m), i.e. the same drive loading per unit area as the caudal fin.
    drive_force_max: float = 44.02  # N
    drive_moment_max: float = 1.752  # N m
    stroke_ratio: float = 0.75  # h0_max / chord (0.0597 m)
    pitch_amplitude_max: float = 0.7853981633974483  # rad (45 deg)
    strouhal_max: float = 0.6
    handover_inflow: float = 2.0  # m/s, as CaudalFinParams
    profile_drag_coefficient: float = 0.02  # as CaudalFinParams (same source)

    def __post_init__(self):
        n_fins = integer("DorsalFinParams.n_fins", self.n_fins, minimum=1)
        object.__setattr__(self, "n_fins", n_fins)
        positive = (
            *("chord", "span", "thickness", "f_max", "yaw_lever_arm", "min_inflow", "mass"),
            *_LIMITS,
        )
        _check_fields(
            self,
            skip=("n_fins",),
            **dict.fromkeys((*positive, "amplitude_lag_cycles"), _POSITIVE),
            pivot=_PIVOT,
            profile_drag_coefficient=_NONNEG,
        )


# Nominal actuator capacities [tau_X N, tau_Y N, tau_Z N, tau_N N m]: docs/model.md §7.1.
# tau_X = 100 N is the caudal fin's design thrust (paper §2.2.1), tau_Y = 50 N and
# tau_N = 1 N m the dorsal pair (paper §2.3.1), tau_Z = 50 N the horizontal copy of the dorsal
# pair ([A] docs/model.md §7.2).
CAPACITIES = np.array([100.0, 50.0, 50.0, 1.0])
CAPACITIES.setflags(write=False)


@dataclass(frozen=True)
class CurrentParams:
    """Ocean current (paper eq. 35, docs/model.md §4.1; defaults: docs/model.md §4.2)."""

    speed: float = 0.3  # m/s, mean current speed V_c [A] docs/model.md §4.2
    direction: float = math.pi / 2  # rad, beta_c in NED (pi/2 = from west to east: cross-current)
    mu: float = 0.05  # 1/s, Gauss-Markov rate (20 s correlation) [A] docs/model.md §4.2
    std: float = 0.05  # m/s, stationary standard deviation of V_c [A] docs/model.md §4.2
    speed_max: float = 1.0  # m/s, V_c is clipped to [0, speed_max] [A] docs/model.md §4.2
    # [A] optional direction random walk (Gauss-Markov on beta_c, docs/model.md §4.2): mu 0.01,
    # std 5 deg.
    direction_mu: float = 0.01  # 1/s
    direction_std: float = 0.0  # rad; 0 keeps the direction fixed (the default)

    def __post_init__(self):
        _check_fields(
            self,
            **dict.fromkeys(("speed", "std", "direction_std"), _NONNEG),
            **dict.fromkeys(("mu", "direction_mu", "speed_max"), _POSITIVE),
        )
        if self.speed > self.speed_max:
            raise ValueError(
                f"CurrentParams.speed = {self.speed!r} exceeds speed_max = {self.speed_max!r}"
            )


@dataclass(frozen=True)
class SimParams:
    """Time stepping (docs/model.md §3.8: dt = 0.05 s, RK4 inside; nothing is stiff).

    The hull takes one RK4 step per control step, except where the time-resolved fins hand it
    one force per flapping sub-step (:attr:`bauv_env.task.TaskConfig.substeps`): the hull's
    fastest eigenvalue is 0.9 1/s, so |lambda dt| = 0.045 and RK4's local error is ~1e-9 of
    the state; the 0.01 s sub-steps of earlier project notes (docs/model.md §11, D17) were sized
    for the foil (41 1/s), which the fin actuators integrate themselves.
    """

    dt: float = 0.05  # s, control step (docs/model.md §3.8)

    def __post_init__(self):
        _check(self, "dt", positive=True)


def mass_matrix(hull: HullParams) -> np.ndarray:
    """M = M_RB + M_A for nu = [u, v, w, r] (docs/model.md §3.2).

    Default: [[401.81, 0, 0, 0], [0, 555.62, 0, 24], [0, 0, 555.62, 0], [0, 24, 0, 126.35]].
    """
    mxg = hull.m * hull.x_g
    return np.array(
        [
            [hull.m - hull.X_udot, 0.0, 0.0, 0.0],
            [0.0, hull.m - hull.Y_vdot, 0.0, mxg],
            [0.0, 0.0, hull.m - hull.Z_wdot, 0.0],
            [0.0, mxg, 0.0, hull.I_z - hull.N_rdot],
        ]
    )


def damping_linear(hull: HullParams) -> np.ndarray:
    """Linear damping magnitudes [|X_u|, |Y_v|, |Z_w|, |N_r|] (kg/s, kg m^2/s)."""
    return -np.array([hull.X_u, hull.Y_v, hull.Z_w, hull.N_r])
