"""How the report writes a number (shared by report.md, the figures and the terminal summary)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def fmt(v: Any, unit: str = "") -> str:
    """4 significant digits and the unit; '—' for None, 'not settled' for an infinite time."""
    if v is None:
        return "—"
    if isinstance(v, float):
        if math.isinf(v):
            return "not settled"
        return f"{v:.4g}{(' ' + unit) if unit else ''}"
    return str(v)


def value_range(vals: list[float | None], unit: str) -> str:
    """'lo–hi unit' of the finite values (one value if they are all equal, '—' if none)."""
    v = [x for x in vals if x is not None and np.isfinite(x)]
    if not v:
        return "—"
    lo, hi = min(v), max(v)
    return fmt(lo, unit) if math.isclose(lo, hi, rel_tol=1e-6, abs_tol=1e-12) else \
        f"{lo:.4g}–{hi:.4g}{(' ' + unit) if unit else ''}"


def mm(v: Any) -> str:
    """A length [m] in mm, 4 significant digits ('—' for None)."""
    return "—" if v is None else f"{1e3 * v:.4g}"


def shown_spans(n_spans: int, limit: int, edge: int) -> list[int]:
    """Every span up to ``limit`` of them, else the first and the last ``edge``."""
    return list(range(n_spans)) if n_spans <= limit else list(range(edge)) + list(range(n_spans - edge, n_spans))


def steady_md(st: dict[str, Any]) -> str:
    """The repetitive state of a crossing (summary.json ``steady``): which span, how, its residual."""
    unit = f"{st.get('unit', 'span')} {st.get('measured_unit')} (entry t = {float(st.get('entry_time_s', 0.0)):.6g} s)"
    res = st.get("residual")
    res_text = "no residual (no one-span map for this loop)" if res is None else f"residual {res:.3g}"
    if st.get("mode") == "exact":
        how = (f"exact, {st.get('method')}: {res_text}, {st.get('iterations')} iteration(s), "
               f"{st.get('map_runs')} one-span runs, {st.get('span_steps')} periods per span"
               + (f" + a partial period of {float(st['partial_period_s']):.6g} s" if st.get("partial_period_s")
                  else ""))
    else:
        how = f"lead-in of {st.get('lead_in_s')} s: {res_text} of the one-span map at its entry"
        if res is not None and st.get("vehicle_residual") is not None:
            how += f" (vehicle states alone {st['vehicle_residual']:.3g})"
    return f"- steady state: measured on {unit}; {how}"
