"""Figures in the style of the paper's Fig. 10 (matplotlib, non-interactive backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figure import plt, save


def time_series(df, path, *, title: str = "") -> Path:
    """Screw and nut displacement against time (Fig. 10a); ``df`` as written by ``jaxworm simulate``."""
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    t_ms = 1e3 * df["time_s"].to_numpy()
    for col, label, style in (
        ("screw_um", "feed screw", "-"),
        ("lower_nut_um", "lower nut", "--"),
        ("upper_nut_um", "upper nut", ":"),
        ("stack_top_um", "stack top", "-."),
    ):
        ax.plot(t_ms, df[col], style, lw=1.2, label=label)
    ax.set_ylabel("displacement (um)")
    ax.legend(loc="upper left", ncol=2, fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title(title)
    ax2.plot(t_ms, df["drive_voltage_fraction"], color="0.4", lw=1.0)
    ax2.set_ylabel("u / U")
    ax2.set_xlabel("time (ms)")
    ax2.grid(alpha=0.3)
    return save(fig, path)


def speed_frequency(df, path, *, title: str = "") -> Path:
    """Speed against drive frequency, one line per load (Fig. 10c)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (direction, load), g in df.groupby(["direction", "load_N"]):
        g = g.sort_values("frequency_Hz")
        ok = g["status"] == "ok"
        line, = ax.plot(g["frequency_Hz"], g["speed_mm_s"], "-o", ms=3, label=f"{direction} {load:g} N")
        if (~ok).any():
            ax.plot(g["frequency_Hz"][~ok], g["speed_mm_s"][~ok], "x", color=line.get_color(), ms=7)
    ax.set_xlabel("drive frequency (Hz)")
    ax.set_ylabel("speed (mm/s)")
    ax.set_title(title or "speed against frequency (x: status not ok)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)


def performance(df, path, *, title: str = "") -> Path:
    """Peak speed and power against load (Fig. 10b and 10d)."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for direction, g in df.groupby("direction"):
        g = g.sort_values("load_N")
        a1.plot(g["load_N"], g["speed_mm_s"], "-o", ms=3, label=direction)
        a2.plot(g["load_N"], g["power_W"], "-o", ms=3, label=direction)
        power = g["power_W"].to_numpy(float)
        if not np.isfinite(power).any():  # no load of this direction gave a usable run
            continue
        i = int(np.nanargmax(power))
        a2.annotate(f"{g['power_W'].iloc[i]:.2f} W at {g['load_N'].iloc[i]:g} N",
                    (g["load_N"].iloc[i], g["power_W"].iloc[i]), textcoords="offset points", xytext=(6, -12),
                    fontsize=8)
    a1.set_xlabel("load (N)")
    a1.set_ylabel("peak speed over frequency (mm/s)")
    a2.set_xlabel("load (N)")
    a2.set_ylabel("output power (W)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(title or "actuator performance")
    return save(fig, path)
