"""The tuned classical agents: their search spaces, designs, stability screen and file format.

A study (:mod:`agents.tune`, ``train.py tune``) searches the design parameters of the PID, the
H-infinity agent or one of the two feedforward + PID agents; this module turns a point of the
search (``params``, plain floats) into a design (plain JSON), screens the design's nominal loop
before any episode runs, builds the agent, and reads and writes the study's ``tuned.json``. The
agents ``pid-tuned=DIR``, ``hinf-tuned=DIR``, ``ff-disturbance-tuned=DIR`` and
``ff-inverse-dynamics-tuned=DIR`` (registered in :mod:`agents`) are built from that file, by the
same code the study scored each candidate with: the loaded agent is the one the study scored,
bit for bit.

Search spaces (every parameter log-uniform; docs/tuning.md says why):

* PID, 8 parameters: per channel c in (x, y, z, psi), ``omega_scale_c`` (0.2-2), a factor on
  the rule's pole-placement bandwidth omega_n (:func:`controllers.tuning.tune_tracking_pid`:
  K_p = 3 M w^2, K_i = M w^3, K_d = 3 M w - d, triple real pole), and ``tf_c`` (0.01-2 s), the
  derivative filter T_f. The rule is every scale 1 and T_f = dt (the ``pid`` agent).
* The feedforward agents (``ff-disturbance``, ``ff-inverse-dynamics``,
  :mod:`agents.classical`), the PID's 8 parameters: they are the PID with the same gains plus a
  feedforward term that has no design parameter, so the search, the rule (their own gains) and
  the stability screen (the feedforward is outside the loop) are the PID's.
* H-infinity, 6 parameters: ``bandwidth_c`` (0.1-5 rad/s), the corner w_b of W_S per channel,
  ``w_ks`` (1e-3-0.5), the weight on the normalised command, and ``shift`` (0.02-0.4 rad/s),
  the guaranteed decay rate (:func:`controllers.hinf.design_tracking_hinf`). The rule is the
  ``hinf`` agent's defaults (0.7, 0.02, 0.1).

Stability screen (:func:`screen`): a candidate whose nominal loop is unstable or has less than
:data:`MIN_PHASE_MARGIN` deg of phase margin or a gain margin below :data:`MIN_GAIN_MARGIN`
(above or, for a conditionally stable loop, below the design gain) in any channel is rejected
before simulation. The PID's loop is the one its rule was designed on (exact ZOH of the nominal
channel with the fins' lags, backward-Euler PID); the H-infinity's is its synthesis loop
(:func:`controllers.loop_shapes.hinf_loop_shapes`), whose synthesis also refuses a loop that is
unstable, continuous or sampled (:class:`controllers.hinf.HinfDesignError`).

File (``tuned.json``, format :data:`FORMAT`): the study's record (:mod:`agents.tune`) with
``agent`` (one of :data:`AGENTS`), ``dt`` and ``design``: for the PID and the feedforward
agents the four gains per channel
(``kp``, ``ki``, ``kd``, ``tf``) and the ``omega_n`` they come from; for the H-infinity the
design parameters (``bandwidth`` x4, ``w_ks``, ``shift``) and, for the record and a check at
load, the discrete controllers' matrices (``controllers``: A, B, C, D, aw per channel) and the
gammas. JSON holds a float's shortest repr, which reads back to the same bits.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from .usage import user_input

__all__ = [
    "FORMAT",
    "TUNED_FILE",
    "AGENTS",
    "CHANNELS",
    "MIN_PHASE_MARGIN",
    "MIN_GAIN_MARGIN",
    "search_space",
    "rule_params",
    "make_design",
    "screen",
    "build_agent",
    "read_tuned",
    "build_pid_tuned",
    "build_hinf_tuned",
    "build_ff_disturbance_tuned",
    "build_ff_inverse_dynamics_tuned",
]

FORMAT = "bauv-tuned/1"
TUNED_FILE = "tuned.json"
AGENTS = ("pid", "hinf", "ff-disturbance", "ff-inverse-dynamics")
#: The agents whose design is the PID's gains (the feedforward agents add a term outside the loop).
PID_FAMILY = ("pid", "ff-disturbance", "ff-inverse-dynamics")
CHANNELS = ("x", "y", "z", "psi")

#: The least phase margin (deg) and gain margin (factor) a candidate's nominal loop must keep in
#: every channel. Looser than the PID rule's own 45 deg and 2 (the search may trade margin for
#: tracking), tight enough to refuse a loop on the edge of instability; the default H-infinity
#: design (PM 29-35 deg, GM 2.3-2.5) passes.
MIN_PHASE_MARGIN = 20.0
MIN_GAIN_MARGIN = 1.5

_PID_SPACE = {
    **{f"omega_scale_{c}": (0.2, 2.0) for c in CHANNELS},
    **{f"tf_{c}": (0.01, 2.0) for c in CHANNELS},
}
_HINF_SPACE = {
    **{f"bandwidth_{c}": (0.1, 5.0) for c in CHANNELS},
    "w_ks": (1e-3, 0.5),
    "shift": (0.02, 0.4),
}
# the hinf agent's design (controllers.hinf.design_tracking_hinf's defaults)
_HINF_RULE = {"bandwidth": 0.7, "w_ks": 0.02, "shift": 0.1}


def search_space(agent: str) -> dict[str, tuple[float, float]]:
    """``{parameter: (low, high)}``, every one searched log-uniform."""
    return dict(_PID_SPACE if _family(agent) == "pid" else _HINF_SPACE)


def _agent(agent: str) -> str:
    from bauv_env.validation import choice

    return choice("agent", agent, AGENTS)


def _family(agent: str) -> str:
    """The design family: "pid" for the agents designed by the PID's gains (:data:`PID_FAMILY`),
    else "hinf"."""
    return "pid" if _agent(agent) in PID_FAMILY else "hinf"


def rule_params(agent: str, dt: float) -> dict[str, float]:
    """The point of the search that is the agent's own design rule (the registered agent of the
    same name: its gains, or the H-infinity's default weights)."""
    if _family(agent) == "pid":
        return {
            **{f"omega_scale_{c}": 1.0 for c in CHANNELS},
            **{f"tf_{c}": float(dt) for c in CHANNELS},
        }
    return {
        **{f"bandwidth_{c}": _HINF_RULE["bandwidth"] for c in CHANNELS},
        "w_ks": _HINF_RULE["w_ks"],
        "shift": _HINF_RULE["shift"],
    }


@lru_cache(maxsize=8)
def _rule_omega(dt: float) -> tuple[float, ...]:
    """The PID rule's omega_n per channel: what :func:`controllers.tuning.tune_tracking_pid`
    finds for the ``pid`` agent (nominal hull, the fins' lags, T_f = dt), the same calls."""
    from bauv_env.params import HullParams
    from controllers.models import channel_models
    from controllers.tuning import max_pole_placement_bandwidth

    from .classical import _pid_design_lags

    lags = _pid_design_lags(dt)
    found = {}
    out = []
    for m, lag in zip(channel_models(HullParams(), u0=0.0), lags, strict=True):
        key = (m.mass, m.damping, float(lag))
        if key not in found:
            found[key] = max_pole_placement_bandwidth(m, dt, float(lag), derivative_filter=dt)
        out.append(found[key])
    return tuple(out)


def make_design(agent: str, params: dict, dt: float) -> dict:
    """The design (plain JSON) of a point of the search; raises what the design raises.

    PID (and the feedforward agents, whose gains are the PID's): ``omega_n = scale x rule`` per
    channel and the pole-placement gains of the nominal
    channel (:func:`controllers.tuning.pole_placement_gains`), with T_f per channel. H-infinity:
    the design parameters, and (built here, so that a synthesis that fails fails here) the
    discrete controllers and gammas.
    """
    _check_params(agent, params)
    dt = float(dt)
    if _family(agent) == "pid":
        from bauv_env.params import HullParams
        from controllers.models import channel_models
        from controllers.tuning import pole_placement_gains

        rule = _rule_omega(dt)
        omega = [rule[i] * float(params[f"omega_scale_{c}"]) for i, c in enumerate(CHANNELS)]
        gains = [
            pole_placement_gains(m, w)
            for m, w in zip(channel_models(HullParams(), u0=0.0), omega, strict=True)
        ]
        return {
            "omega_n": omega,
            "kp": [float(g[0]) for g in gains],
            "ki": [float(g[1]) for g in gains],
            "kd": [float(g[2]) for g in gains],
            "tf": [float(params[f"tf_{c}"]) for c in CHANNELS],
        }
    design = _hinf_keys(
        {
            "bandwidth": [float(params[f"bandwidth_{c}"]) for c in CHANNELS],
            "w_ks": float(params["w_ks"]),
            "shift": float(params["shift"]),
        }
    )
    tracking = _hinf_design(design, dt)
    design["gammas"] = [float(g) for g in tracking.gammas]
    design["controllers"] = _controllers(tracking)
    return design


def _hinf_keys(design: dict) -> dict:
    return {k: design[k] for k in ("bandwidth", "w_ks", "shift")}


def _hinf_design(design: dict, dt: float):
    from bauv_env.params import HullParams

    from .classical import _tracking_hinf

    keys = _hinf_keys(design)
    keys["bandwidth"] = tuple(float(b) for b in keys["bandwidth"])
    return _tracking_hinf(HullParams(), float(dt), **keys)


def _controllers(tracking) -> list[dict]:
    out = []
    for d in tracking.designs:
        A, B, C, D = (np.asarray(a, dtype=float) for a in d.K_d)
        out.append(
            {
                "channel": d.name,
                "A": A.tolist(),
                "B": B.tolist(),
                "C": C.tolist(),
                "D": D.tolist(),
                "aw": np.asarray(d.aw, dtype=float).tolist(),
            }
        )
    return out


def _check_params(agent: str, params) -> None:
    space = search_space(agent)
    if not isinstance(params, dict) or set(params) != set(space):
        raise ValueError(f"params of a {agent} study must be {sorted(space)}, got {params!r}")
    for k, v in params.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"params[{k!r}] must be a positive finite number, got {v!r}")


def screen(agent: str, design: dict, dt: float) -> str | None:
    """None if the design's nominal loop is stable with margins in every channel, else why not
    (one line): the rejection of a candidate before any episode runs. A feedforward agent is
    judged on its PID's loop: its feedforward term is outside the loop."""
    if _family(agent) == "pid":
        from bauv_env.params import HullParams
        from controllers.models import channel_models
        from controllers.tuning import channel_closed_loop_poles, pid_loop_margins

        from .classical import _pid_design_lags

        lags = _pid_design_lags(dt)
        for i, m in enumerate(channel_models(HullParams(), u0=0.0)):
            g = tuple(float(design[k][i]) for k in ("kp", "ki", "kd", "tf"))
            radius = float(np.max(np.abs(channel_closed_loop_poles(m, g, dt, float(lags[i])))))
            if not radius < 1.0:
                return f"channel {m.name}: nominal closed loop unstable (max |z| = {radius:.4f})"
            mg = pid_loop_margins(m, g, dt, float(lags[i]))
            why = _margin_problem(mg.phase_margin, mg.gain_margin, mg.gain_reduction_margin)
            if why:
                return f"channel {m.name}: {why}"
        return None
    from controllers.loop_shapes import hinf_loop_shapes

    for name, shape in hinf_loop_shapes(_hinf_design(design, dt)).items():
        if not shape.stable:
            return (
                f"channel {name}: nominal closed loop unstable (max Re = {shape.pole_radius:.4g})"
            )
        why = _margin_problem(shape.phase_margin, shape.gain_margin, shape.gain_reduction_margin)
        if why:
            return f"channel {name}: {why}"
    return None


def _margin_problem(pm, gm, grm) -> str | None:
    if not (math.isfinite(pm) and pm >= MIN_PHASE_MARGIN):
        return f"phase margin {pm:.3g} deg < {MIN_PHASE_MARGIN:g}"
    if not gm >= MIN_GAIN_MARGIN:
        return f"gain margin {gm:.3g} < {MIN_GAIN_MARGIN:g}"
    if not grm <= 1.0 / MIN_GAIN_MARGIN:
        return f"gain-reduction margin {grm:.3g} > 1/{MIN_GAIN_MARGIN:g}"
    return None


def _pid_gains(design: dict, source: str):
    from controllers.pid import PIDGains

    return PIDGains(design["kp"], design["ki"], design["kd"], design["tf"], CHANNELS, source)


def build_agent(env, agent: str, design: dict, *, source: str = "tuned"):
    """The agent of a design: a :class:`~agents.classical.PIDAgent` (or one of the feedforward
    agents, its subclasses) with its gains, or a :class:`~agents.classical.HinfAgent` with its
    design parameters. Batched, as they are."""
    from .classical import (
        DisturbanceFeedforwardAgent,
        HinfAgent,
        InverseDynamicsFeedforwardAgent,
        PIDAgent,
    )

    classes = {
        "pid": PIDAgent,
        "ff-disturbance": DisturbanceFeedforwardAgent,
        "ff-inverse-dynamics": InverseDynamicsFeedforwardAgent,
    }
    if _family(agent) == "pid":
        return classes[agent](env, gains=_pid_gains(design, source))
    return HinfAgent(env, design=_hinf_keys(design))


# -- the file ---------------------------------------------------------------------------------


def _file_of(path) -> Path:
    if not isinstance(path, (str, Path)) or str(path) == "":
        raise ValueError(
            f"a tuned agent needs path=DIR, the folder `train.py tune --out DIR` wrote, got "
            f"{path!r}"
        )
    p = Path(path)
    return p / TUNED_FILE if p.is_dir() or p.suffix != ".json" else p


def _numbers(file, where, value, n=4, positive=False):
    if not isinstance(value, list) or len(value) != n:
        raise ValueError(f"{str(file)!r}: {where} must be a list of {n} numbers, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{str(file)!r}: {where} must hold finite numbers, got {value!r}")
        if v < 0 or (positive and v == 0):
            raise ValueError(f"{str(file)!r}: {where} must be positive, got {value!r}")
    return value


def read_tuned(path, agent: str | None = None) -> dict:
    """The record of ``path`` (a study folder or its ``tuned.json``), checked: format, agent
    (``agent`` given: "pid"/"pid-tuned", "hinf"/"hinf-tuned", "ff-disturbance"/
    "ff-disturbance-tuned", ...: the one it must hold), dt and
    the design's numbers. ValueError naming the file otherwise."""
    with user_input():
        file = _file_of(path)
        if not file.is_file():
            raise FileNotFoundError(
                f"{str(file)!r} does not exist: a tuned agent loads the folder "
                "`train.py tune --out DIR` wrote"
            )
        try:
            data = json.loads(file.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, ValueError) as err:
            raise ValueError(
                f"{str(file)!r} is not a tuned agent's file (not JSON: {err})"
            ) from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            got = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise ValueError(
                f"{str(file)!r} is not a tuned agent's file (format {got!r}, expected {FORMAT!r})"
            )
        kind = data.get("agent")
        if kind not in AGENTS:
            raise ValueError(f"{str(file)!r}: agent must be one of {AGENTS}, got {kind!r}")
        if agent is not None:
            want = agent.removesuffix("-tuned")
            if kind != want:
                raise ValueError(
                    f"{str(file)!r} holds a tuned {kind} agent, not a {want} one: load it as "
                    f"{kind}-tuned=DIR"
                )
        dt = data.get("dt")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0:
            raise ValueError(f"{str(file)!r}: dt must be a positive number, got {dt!r}")
        design = data.get("design")
        if not isinstance(design, dict):
            raise ValueError(
                f"{str(file)!r} holds no design (the study completed no trial?): got {design!r}"
            )
        if kind in PID_FAMILY:
            for k in ("kp", "ki", "kd", "tf"):
                _numbers(file, f"design.{k}", design.get(k))
        else:
            _numbers(file, "design.bandwidth", design.get("bandwidth"), positive=True)
            for k in ("w_ks", "shift"):
                _numbers(file, f"design.{k}", [design.get(k)], n=1, positive=True)
            if not isinstance(design.get("controllers"), list):
                raise ValueError(f"{str(file)!r}: design.controllers must be a list")
        return data


def _check_dt(env, data, file) -> None:
    from .base import unwrap

    dt = float(unwrap(env).config.dt)
    if dt != float(data["dt"]):
        raise ValueError(
            f"{str(file)!r} was tuned at dt = {data['dt']} s, the env steps at {dt} s: tune "
            "again for this dt"
        )


def _build_pid_family(env, kind: str, path):
    data = read_tuned(path, kind)
    with user_input():
        _check_dt(env, data, _file_of(path))
        agent = build_agent(env, kind, data["design"], source=f"tuned: {_file_of(path)}")
    agent.tuned = data
    return agent


def build_pid_tuned(env, *, path=None, allow_pickle: bool = False):
    """``pid-tuned=DIR``: a PIDAgent with the gains a study saved (``allow_pickle`` is
    accepted, as by every ``NAME=PATH`` agent, and means nothing here: the file is JSON)."""
    return _build_pid_family(env, "pid", path)


def build_ff_disturbance_tuned(env, *, path=None, allow_pickle: bool = False):
    """``ff-disturbance-tuned=DIR``: the paper's feedforward + PID with the gains a study of
    ``train.py tune --agent ff-disturbance`` saved (needs ``observe_current=True``)."""
    return _build_pid_family(env, "ff-disturbance", path)


def build_ff_inverse_dynamics_tuned(env, *, path=None, allow_pickle: bool = False):
    """``ff-inverse-dynamics-tuned=DIR``: the inverse-dynamics feedforward + PID with the gains a
    study of ``train.py tune --agent ff-inverse-dynamics`` saved (needs
    ``observe_current=True``)."""
    return _build_pid_family(env, "ff-inverse-dynamics", path)


def build_hinf_tuned(env, *, path=None, allow_pickle: bool = False):
    """``hinf-tuned=DIR``: a HinfAgent synthesised with the design parameters a study saved;
    its discrete controllers must be the saved ones, bit for bit (another version of the
    synthesis libraries that gives another controller is refused, naming the file)."""
    data = read_tuned(path, "hinf")
    file = _file_of(path)
    with user_input():
        _check_dt(env, data, file)
    agent = build_agent(env, "hinf", data["design"])
    if _controllers(agent.design) != data["design"]["controllers"]:
        with user_input():
            raise ValueError(
                f"{str(file)!r}: the H-infinity synthesis here gives other controllers than the "
                "study's for the same design parameters (other versions of python-control or "
                "slycot?): tune again here"
            )
    agent.tuned = data
    return agent
