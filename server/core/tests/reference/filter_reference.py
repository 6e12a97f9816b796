#!/usr/bin/env python3
"""Regenerates server/core/tests/fixtures/filter_reference.json from SciPy.

    pip install scipy && python3 server/core/tests/reference/filter_reference.py

Each case stores SciPy's `butter(order, cutoff_hz, fs=rate_hz)` coefficients
and `filtfilt(b, a, x, padtype="odd", padlen=padlen)` of a fixed input, so the
Rust test needs neither Python nor SciPy.
"""
import json
import pathlib

import numpy as np
import scipy
from scipy import signal

CASES = [
    # order, cutoff Hz, rate Hz, padlen, samples: the paper's filter first.
    (2, 1.0, 120.0, 120, 1201),
    (2, 1.0, 120.0, 120, 121),
    (4, 5.0, 120.0, 60, 500),
    (1, 2.0, 100.0, 30, 200),
    (3, 10.0, 1000.0, 100, 400),
]


def main():
    rng = np.random.default_rng(20161)
    cases = []
    for order, cutoff, rate, padlen, n in CASES:
        t = np.arange(n) / rate
        x = 0.02 * np.sin(2 * np.pi * 0.3 * t) + 0.005 * np.sin(2 * np.pi * 7.0 * t + 0.4) + 1e-3 * rng.standard_normal(n) + 0.01
        b, a = signal.butter(order, cutoff, fs=rate)
        y = signal.filtfilt(b, a, x, padtype="odd", padlen=padlen)
        cases.append({
            "order": order, "cutoff_hz": cutoff, "rate_hz": rate, "padlen": padlen,
            "b": b.tolist(), "a": a.tolist(), "x": x.tolist(), "y": y.tolist(),
        })
    out = pathlib.Path(__file__).resolve().parents[1] / "fixtures" / "filter_reference.json"
    out.write_text(json.dumps({"scipy": scipy.__version__, "cases": cases}, indent=0))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
