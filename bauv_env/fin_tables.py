"""The default fins' envelopes, computed once and shipped with the package.

The constrained fin envelope (:mod:`bauv_env.fin_kinematics`) takes about 2 s per fin to
search; every process that builds the default actuator would pay it. So the envelopes of the
default ``CaudalFinParams()`` and ``DorsalFinParams()`` in water of 1025 kg/m^3 are stored in
``bauv_env/data/fin_envelope.json`` (plain JSON: numbers and names, nothing executable) under
the full key they were computed from (:func:`bauv_env.fin_kinematics.envelope_key`). A fin
whose key is not in the file is computed. ``tests/test_fin_kinematics.py`` recomputes both and
requires the file to match bit for bit, so the file cannot drift from the code; after a change
to the search or to the default fins, regenerate it with::

    python -m bauv_env.fin_tables
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

__all__ = ["TABLE_PATH", "shipped_envelope", "table_record", "write_tables"]

TABLE_PATH = Path(__file__).with_name("data") / "fin_envelope.json"
_SCALARS = ("pivot", "semichord", "span", "handover", "kappa", "handover_mismatch")


def table_record(env) -> dict:
    """A FinEnvelope as JSON-ready lists (complex harmonics as [real, imag] pairs)."""
    from .fin_kinematics import ARRAYS

    rec = {k: getattr(env, k).tolist() for k in ARRAYS}
    h = np.asarray(env.harmonics)
    rec["harmonics"] = np.stack([h.real, h.imag], axis=-1).tolist()
    rec.update({k: getattr(env, k) for k in _SCALARS})
    return rec


def _from_record(rec: dict):
    from .fin_kinematics import ARRAYS, make_envelope

    arrays = {k: np.array(rec[k], dtype=float) for k in ARRAYS}
    h = np.array(rec["harmonics"], dtype=float)
    arrays["harmonics"] = h[..., 0] + 1j * h[..., 1]
    return make_envelope(arrays, **{k: float(rec[k]) for k in _SCALARS})


@functools.lru_cache(maxsize=1)
def _shipped() -> dict:
    if not TABLE_PATH.exists():
        return {}
    data = json.loads(TABLE_PATH.read_text(encoding="utf-8"))
    return {tuple(e["key"]): e["envelope"] for e in data["envelopes"]}


@functools.lru_cache(maxsize=8)
def shipped_envelope(key: tuple):
    """The shipped FinEnvelope for ``key``, or None when the file has no such fin."""
    rec = _shipped().get(key)
    return None if rec is None else _from_record(rec)


def write_tables(path=TABLE_PATH) -> Path:
    """Compute the default fins' envelopes and write them to ``path`` (JSON)."""
    from .fin_kinematics import compute_envelope, envelope_key
    from .params import CaudalFinParams, DorsalFinParams

    rho = 1025.0
    entries = []
    for fin in (CaudalFinParams(), DorsalFinParams()):
        entries.append(
            {
                "key": list(envelope_key(fin, rho)),
                "envelope": table_record(compute_envelope(fin, rho)),
            }
        )
    text = json.dumps(
        {
            "what": "constrained fin envelopes of the default fins (bauv_env/fin_kinematics.py)",
            "regenerate": "python -m bauv_env.fin_tables",
            "envelopes": entries,
        },
        indent=1,
    )
    path = Path(path)
    path.write_text(text + "\n", encoding="utf-8")
    _shipped.cache_clear()
    shipped_envelope.cache_clear()
    return path


if __name__ == "__main__":
    print(write_tables())
