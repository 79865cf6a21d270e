"""An identification as text (the command line's table) and as JSON (``--json``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .estimates import IdentificationResult


def _number(value: float) -> str:
    if not math.isfinite(value):
        return "-"
    return f"{value:.6g}"


def describe(result: IdentificationResult) -> str:
    """The record, the differentiator, the fit and the estimates, one table."""
    record = result.record
    lines = [
        f"record {record.source or '(in memory)'}: {record.n_samples} samples over "
        f"{record.duration_s:.3f} s at {1e3 * record.dt_s:.3g} ms"
    ]
    lines += [f"  {note}" for note in record.notes]
    noise = result.noise
    lines.append(
        f"sensor noise estimated from the record: q {np.max(noise.q):.2g} rad, "
        f"q' {np.max(noise.v):.2g} rad/s"
        + ("" if noise.a is None else f", q'' {np.max(noise.a):.2g} rad/s^2")
        + " (largest over the joints)"
    )
    filt, post = result.differentiator, result.equation_filter
    if filt is None:
        lines.append("q'': the record's own (no differentiation)")
    else:
        lines.append(
            f"differentiation L1 (the same on q, q', q'' and tau): {filt.describe()}; "
            f"{result.routes.describe()}"
        )
    if post is None:
        lines.append(f"equations: not filtered ({result.smoothing_selection})")
    else:
        lines.append(f"equations (regressor rows and torques) low-passed by L2: {post.describe()}")
        lines.append(f"  {result.smoothing_selection}")
    cut = (0 if filt is None else filt.edge) + (0 if post is None else post.edge)
    if cut:
        lines.append(
            f"  the first and last {cut} samples ({1e3 * cut * record.dt_s:.0f} ms) are not used"
        )
    n, R, _ = result.A.shape
    lines.append(
        f"fit: {n} samples x {R} equations, weighted least squares; condition number "
        f"{result.excitation.condition:.3g} (columns scaled)"
    )
    for row in result.fit_quality():
        lines.append(
            f"  {row['joint']} ({row['equation']}): residual RMS {row['residual_rms']:.3g} N m "
            f"of {row['measured_rms']:.3g}, R^2 {row['r2']:.6f}"
        )
    header = ("parameter", "unit", "nominal", "identified", "95 % CI +-", "noise bias", "change")
    table = [header]
    for e in result.estimates:
        change = (
            f"{100 * (e.value / e.nominal - 1):+.2f} %"
            if e.nominal and math.isfinite(e.value)
            else "-"
        )
        table.append(
            (
                e.name,
                e.unit,
                _number(e.nominal),
                _number(e.value),
                "held" if e.held else _number(e.ci95),
                "" if e.held else f"{e.bias:+.2g}",
                change,
            )
        )
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for row in table:
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    lines += [f"warning: {w}" for w in result.warnings]
    return "\n".join(lines)


def summary(result: IdentificationResult) -> dict[str, Any]:
    """Everything of :func:`describe` as JSON-ready values."""
    filt = result.differentiator
    record = result.record

    def finite(value: float) -> float | None:
        return float(value) if math.isfinite(value) else None

    return {
        "record": {
            "source": record.source,
            "samples": record.n_samples,
            "duration_s": record.duration_s,
            "dt_s": record.dt_s,
            "notes": list(record.notes),
            "stated_noise": record.noise,
        },
        "robot": {"name": result.robot.name, "source": result.robot.source},
        "noise_estimated": {
            "q_rad": [float(s) for s in result.noise.q],
            "v_rad_s": [float(s) for s in result.noise.v],
            "a_rad_s2": None if result.noise.a is None else [float(s) for s in result.noise.a],
        },
        "differentiator": _filter(filt, result),
        "equation_filter": _filter(result.equation_filter, None),
        "smoothing_selection": result.smoothing_selection,
        "condition_number": result.excitation.condition,
        "fit": result.fit_quality(),
        "estimates": [
            {
                "name": e.name,
                "unit": e.unit,
                "nominal": e.nominal,
                "value": finite(e.value),
                "ci95": finite(e.ci95),
                "noise_bias": finite(e.bias),
                "held": e.held or None,
            }
            for e in result.estimates
        ],
        "warnings": list(result.warnings),
    }


def _filter(filt, result) -> dict[str, Any] | None:
    """A smoother as JSON (with the readings' routes for the differentiation's)."""
    if filt is None:
        return None
    out: dict[str, Any] = {
        "kind": "gaussian",
        "sigma_s": filt.sigma_s,
        "kernel_half_width_s": filt.half_width * filt.dt_s,
        "delay_s": filt.delay_s,
        "gain_0.99_hz": filt.gain_frequency_hz(0.99),
        "gain_0.5_hz": filt.gain_frequency_hz(0.5),
        "noise_gain": [filt.noise_gain(d) for d in range(3)],
    }
    if result is not None:
        out["routes"] = {
            "velocity": result.routes.velocity,
            "acceleration": result.routes.acceleration,
        }
    return out
