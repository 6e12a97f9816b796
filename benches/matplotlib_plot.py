#!/usr/bin/env python3
"""The figure of benches/plots.rs drawn with matplotlib's Agg backend, timed warm.

    pip install matplotlib && python3 benches/matplotlib_plot.py
"""
import io
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

t = np.arange(1200) / 120.0
wave = lambda a, p: a * np.sin(0.7 * t + p) + 0.1 * np.cos(5.0 * t)  # noqa: E731


def draw(to_png):
    fig, ax = plt.subplots(figsize=(12.5, 8.333), dpi=96)
    ax.plot(t, wave(1.0, 0.0), "k-", label="reference")
    ax.plot(t, wave(1.3, 0.2), "-.", color="#0072b2", label="trial 1")
    ax.plot(t, wave(1.02, 0.01), "--", color="#d55e00", label="trial 18")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("error (cm)")
    ax.set_title("Tracking error")
    ax.grid(True, color="#e0e0e0")
    ax.legend(loc="upper right")
    if to_png:
        fig.savefig(io.BytesIO(), format="png", dpi=96)
    else:
        fig.canvas.draw()
        fig.canvas.buffer_rgba()
    plt.close(fig)


for to_png, name in [(False, "render (canvas.draw)"), (True, "render + PNG")]:
    draw(to_png)
    n = 20
    start = time.perf_counter()
    for _ in range(n):
        draw(to_png)
    ms = (time.perf_counter() - start) / n * 1e3
    print(f"matplotlib {matplotlib.__version__} Agg, 1200x800, 3 lines x 1200 points, {name}: {ms:.1f} ms")
