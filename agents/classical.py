"""The classical controllers as agents: PID, H-infinity, two feedforwards + PID, and zero.

The two feedforward agents differ in what they feed forward:

* :class:`DisturbanceFeedforwardAgent` (``ff-disturbance``) is the paper's §3.3: the PID plus
  C_ff = -G_d/G_p of the measured current, nothing else. Its set-point response is the PID's
  (the paper says so; a test checks it on BAUV-Step-v0, bit for bit).
* :class:`InverseDynamicsFeedforwardAgent` (``ff-inverse-dynamics``, also registered as
  ``feedforward``, its old name) is the project's: the PID plus the computed force of the
  reference's velocity and acceleration (the hull's inverse dynamics), which contains C_ff.

Each agent is an adapter: it decodes the observation by name (``env.layout``), hands physical
signals (m, rad, m/s, N) to a control law of :mod:`controllers` (which knows nothing of
gymnasium), and normalises the law's force by the env's capacities, the same normalisation the
env's actuators undo. The laws are designed on the *nominal* model (``nominal=HullParams()``
unless given, the nominal capacities and fin lags), never on the env's true plant parameters,
and they never see a scenario (``scenario=``, docs/scenarios.md): they read only the
observation, which carries what the vehicle's sensors measure (noise, bias and delay
included), not the episode's true hull, fins or current. So model-mismatch studies need no code
change, and a feedforward agent's "measured current" is the sensed one.

Channels: surge tracks the body-frame x error, sway the y error, heave the z error and yaw the
heading error (heading is held at psi_ref = 0, docs/model.md §5.1).

Batches: ``predict`` takes one observation or a batch (N, obs_dim), one row per sub-env of the
native vector env, and keeps one controller state per row (the PID's integrals, derivative
filters and previous errors, the H-infinity state-space states), restarting a row when SB3's
``episode_start`` marks it. The laws run on the whole batch in numpy, and each row's action has
the same bits as an agent fed that row alone (the evaluation relies on it:
:func:`agents.evaluation.rollout_batch`, tests/test_batched_evaluation.py).

The agents are registered by name in :mod:`agents` (the package's table of built-ins).
"""

from __future__ import annotations

from functools import cached_property, lru_cache

import numpy as np

from bauv_env.actuators import normalize
from bauv_env.params import HullParams

from .base import unwrap

__all__ = [
    "ControllerAgent",
    "PIDAgent",
    "HinfAgent",
    "DisturbanceFeedforwardAgent",
    "InverseDynamicsFeedforwardAgent",
    "FeedforwardAgent",
    "ZeroAgent",
]


class ControllerAgent:
    """Observation -> physical tracking errors -> control law -> normalised action."""

    batched = True  # predict takes a batch, one controller state per row (agents.base)

    def __init__(self, env, *, nominal: HullParams | None = None):
        base = unwrap(env)
        if nominal is not None and not isinstance(nominal, HullParams):
            raise TypeError(f"nominal must be a HullParams, got {type(nominal).__name__}")
        self.layout = base.layout
        self.capacities = np.asarray(base.capacities, dtype=float)
        self.dt = float(base.config.dt)
        self.nominal = nominal or HullParams()
        self.action_space = base.action_space

    # the control law: overridden by each agent
    def force(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def reset(self, mask=None) -> None:
        """Forget the controller state: all of it, or with ``mask`` (one bool per row of a
        batch of observations) only that of the rows where it is true."""

    @property
    def loop_shapes(self) -> dict:
        """``{channel: controllers.loop_shapes.LoopShape}``: the feedback design's margins,
        bandwidths, peaks and S, T, KS per channel, on the loop it was designed on; empty for
        an agent without a feedback loop."""
        return {}

    def errors(self, obs: np.ndarray) -> np.ndarray:
        """[e_x, e_y, e_z] body frame (m) and the heading error (rad), shape (..., 4)."""
        get = self.layout.get
        return np.concatenate([get(obs, "error_body"), get(obs, "heading_error")], axis=-1)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """stable-baselines3's signature; classical agents are deterministic and stateless
        towards the caller (their controller state lives inside the agent).

        ``observation`` is one observation (obs_dim,) or a batch (N, obs_dim), one row per
        sub-env of a vector env: the agent then keeps N independent controller states, and
        row i's action has the same bits as a lone agent's on row i's episode (every
        operation is per row). ``episode_start`` (N bools, as SB3's VecEnvs give) restarts
        the controller state of the rows where it is true; all true (or a single
        observation's ``[True]``) restarts everything, and the next batch may have another
        size.
        """
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim == 0 or obs.shape[-1] != self.layout.size:
            raise ValueError(
                f"observation must have {self.layout.size} entries (the env's layout), or be a "
                f"batch (N, {self.layout.size}), got shape {obs.shape}"
            )
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool)
            batch = obs.shape[:-1]
            if starts.size != max(int(np.prod(batch)), 1):
                raise ValueError(
                    f"episode_start must have one entry per observation (batch shape "
                    f"{batch}), got shape {starts.shape}"
                )
            if starts.all():
                self.reset()
            elif starts.any():
                self.reset(starts.reshape(batch))
        tau = self.force(obs)
        return normalize(tau, self.capacities).astype(np.float32), state


def _pid_limits(capacities):
    return -capacities, capacities


@lru_cache(maxsize=32)
def _tuned_pid_gains(nominal: HullParams, dt: float):
    """The PID agent's design: :func:`controllers.tuning.tune_tracking_pid` on the nominal
    hull, with the loop's real fin lags and a derivative filter of one control step.

    * Lags: the nominal fins' own amplitude time constants, one flapping period per channel
      (0.190 s caudal, 0.167 s dorsal and heave pairs), instead of the generic 0.2 s.
    * T_f = dt: the filter pole at 1/dt = 20 rad/s sits 20x above the tuned crossovers
      (0.56-0.92 rad/s) and below the Nyquist frequency pi/dt = 63 rad/s; the default 2 dt
      costs phase at crossover, hence bandwidth under the same margins (PM >= 45 deg, GM >= 2).

    Measured on BAUV-Lemniscate-v0, seed 0: RMSE 0.494 m and ITAE 286 with these choices,
    0.501 m and 410 with the generic ones. Both are close to the floor set by the start from
    rest (inverse-dynamics feedforward with a perfect model: 0.489 m), which no feedback gain
    can beat.
    """
    from controllers.tuning import tune_tracking_pid

    lags = _pid_design_lags(dt)
    return tune_tracking_pid(nominal, dt=dt, actuator_lag=lags, derivative_filter=dt)


def _pid_design_lags(dt: float):
    """The fin lags (s, per channel) the PID design puts in its loop: the nominal fins' own
    amplitude time constants."""
    from bauv_env.actuators import make_actuator

    return make_actuator("fins", dt=dt, substeps=1).time_constants


@lru_cache(maxsize=32)
def _tuned_pid_loop_shapes(nominal: HullParams, dt: float):
    from controllers.loop_shapes import pid_loop_shapes

    return pid_loop_shapes(_tuned_pid_gains(nominal, dt), nominal, dt, _pid_design_lags(dt))


class PIDAgent(ControllerAgent):
    """Four-channel PID with filtered derivative and back-calculation anti-windup.

    Gains from :func:`controllers.tuning.tune_tracking_pid` on the nominal model (the tuning
    method is stated there), unless ``gains`` (a :class:`controllers.pid.PIDGains`) is given.
    """

    def __init__(self, env, *, nominal=None, gains=None, anti_windup="back-calculation"):
        super().__init__(env, nominal=nominal)
        from controllers.pid import PID, PIDGains

        if gains is None:
            gains = _tuned_pid_gains(self.nominal, self.dt)
        elif not isinstance(gains, PIDGains):
            raise TypeError(f"gains must be a controllers.pid.PIDGains, got {type(gains).__name__}")
        self.gains = gains
        u_min, u_max = _pid_limits(self.capacities)
        self.pid = PID(gains, self.dt, u_min=u_min, u_max=u_max, anti_windup=anti_windup)

    def reset(self, mask=None):
        self.pid.reset(mask)

    @cached_property
    def loop_shapes(self) -> dict:
        """Per channel, :func:`controllers.loop_shapes.pid_loop_shapes` of the agent's gains on
        the loop the tuning used (sampled at the env's dt, exact ZOH of the nominal channel with
        the fins' lags, backward-Euler PID); given gains are judged on that same loop."""
        if self.gains is _tuned_pid_gains(self.nominal, self.dt):
            return _tuned_pid_loop_shapes(self.nominal, self.dt)  # shared by the PID agents
        from controllers.loop_shapes import pid_loop_shapes

        return pid_loop_shapes(self.gains, self.nominal, self.dt, _pid_design_lags(self.dt))

    def force(self, obs):
        return self.pid.update(self.errors(obs))


def _require_current(layout, agent: str) -> None:
    if "current_body" not in layout.names:
        raise ValueError(
            f"the {agent} agent needs the measured current: make the env with observe_current=True"
        )


class DisturbanceFeedforwardAgent(PIDAgent):
    """The paper's feedforward + feedback (§3.3, Fig. 10): PID plus C_ff = -G_d/G_p.

    tau = PID(e) + tau_ff, tau_ff = D(nu_r) nu_r - D(nu) nu with nu = nu_r + nu_c
    (:func:`controllers.feedforward.disturbance_feedforward`): the force the measured current
    adds to the hull, cancelled. On a linear channel it is the paper's static C_ff = -d, so
    tau_ff = -d v_c (docs/model.md §8.5); yaw has no current term (C_ff = 0). Nothing of the
    reference is fed forward, so without a current tau_ff is exactly 0 and the set-point
    response is the PID's, as the paper says ("the two designs have identical performance for
    set-point tracking"; tested on BAUV-Step-v0). The PID is :class:`PIDAgent`'s, same gains.
    Needs ``observe_current=True``.
    """

    def __init__(self, env, **options):
        super().__init__(env, **options)
        _require_current(self.layout, "ff-disturbance")

    def force(self, obs):
        from controllers.feedforward import disturbance_feedforward

        get = self.layout.get
        tau_ff = disturbance_feedforward(
            self.nominal, get(obs, "velocity_rel"), get(obs, "current_body")
        )
        return self.pid.update(self.errors(obs), feedforward=tau_ff)


class InverseDynamicsFeedforwardAgent(PIDAgent):
    """The project's model-based (computed-force) feedforward plus PID feedback.

    tau = tau_ff + PID(e), tau_ff = M nu_ref' + C_RB(nu_r) nu_r + D(nu_r) nu_r at the desired
    relative velocity nu_r = nu_ref - nu_c: inverse dynamics of the nominal hull at the
    reference's velocity and acceleration and, through the relative velocity, C_ff = -G_d/G_p
    of the measured current (the damping times the current, docs/model.md §8.5). It is not the
    paper's feedforward (that is :class:`DisturbanceFeedforwardAgent`): feeding the reference
    forward changes the set-point response, which the paper's C_ff leaves to the PID.
    Registered as ``ff-inverse-dynamics`` and, under its old name, ``feedforward`` (an alias).
    Needs ``observe_current=True``.
    """

    def __init__(self, env, **options):
        super().__init__(env, **options)
        _require_current(self.layout, "ff-inverse-dynamics")

    def force(self, obs):
        from controllers.feedforward import feedforward_force

        get = self.layout.get
        vel = get(obs, "ref_velocity_body")
        acc = get(obs, "ref_acceleration_body")
        r = get(obs, "velocity_rel")[..., 3:4]
        # body-frame derivative of the body-frame reference velocity: R^T a - r x v
        acc = acc + np.concatenate([r * vel[..., 1:2], -r * vel[..., 0:1], 0 * r], axis=-1)
        tau_ff = feedforward_force(self.nominal, vel, acc, get(obs, "current_body"))
        return self.pid.update(self.errors(obs), feedforward=tau_ff)


#: The inverse-dynamics agent's old class name, kept for code that imports it.
FeedforwardAgent = InverseDynamicsFeedforwardAgent


@lru_cache(maxsize=32)
def _tracking_hinf(nominal: HullParams, dt: float, **design):
    """:func:`controllers.hinf.design_tracking_hinf` on the nominal hull at ``dt``; ``design``
    (hashable: ``bandwidth`` as a tuple) overrides its ``bandwidth``, ``w_ks`` or ``shift``."""
    from controllers.hinf import design_tracking_hinf

    return design_tracking_hinf(nominal, dt=dt, **design)


HINF_DESIGN_KEYS = ("bandwidth", "w_ks", "shift")


class HinfAgent(ControllerAgent):
    """Per-channel H-infinity mixed-sensitivity controllers on the nominal position plants.

    Designed by :func:`controllers.hinf.design_tracking_hinf` when the agent is built (cached
    per nominal model and dt), reduced, discretised at the env's dt and checked for closed-loop
    stability there; ``agent.gammas`` reports the achieved gamma per channel.

    ``design`` (optional) overrides the design parameters of
    :func:`controllers.hinf.design_tracking_hinf`: a dict of any of ``bandwidth`` (one number
    or four, rad/s), ``w_ks`` and ``shift`` (the tuned agents of :mod:`agents.tuned`); without
    it the agent is the default design, unchanged.
    """

    def __init__(self, env, *, nominal=None, design=None):
        super().__init__(env, nominal=nominal)
        if design is None:
            self.design = _tracking_hinf(self.nominal, self.dt)
        else:
            if not isinstance(design, dict) or not set(design) <= set(HINF_DESIGN_KEYS):
                raise ValueError(f"design must be a dict of {HINF_DESIGN_KEYS}, got {design!r}")
            keys = dict(design)
            if "bandwidth" in keys:
                keys["bandwidth"] = tuple(float(b) for b in np.atleast_1d(keys["bandwidth"]))
            self.design = _tracking_hinf(self.nominal, self.dt, **keys)
        self.gammas = self.design.gammas
        self.law = self.design.controller(u_min=-self.capacities, u_max=self.capacities)

    def reset(self, mask=None):
        self.law.reset(mask)

    @cached_property
    def loop_shapes(self) -> dict:
        """Per channel, :func:`controllers.loop_shapes.hinf_loop_shapes` of the design: the
        continuous synthesis loop with the reduced controller, gamma and the weights."""
        from controllers.loop_shapes import hinf_loop_shapes

        return hinf_loop_shapes(self.design)

    def force(self, obs):
        return self.law.update(self.errors(obs))


class ZeroAgent(ControllerAgent):
    """Commands nothing: the floor every controller must beat (drift with the current)."""

    def force(self, obs):
        return np.zeros(obs.shape[:-1] + (4,))
