"""The critical step against the exact linear limit and against real runs of the nonlinear model.

    python scripts/check_stability.py [--out results/engine]

For designs across the factor ranges, in both directions: the critical step
(:func:`jaxworm.engine.timestep.critical_time_step`, Gershgorin's row sums on the stiffest linear
system), the exact limit of that linear system (the largest h with 4 I - h^2 K~ - 2 h C~ positive
definite, by bisection on its smallest eigenvalue), and the largest growth rate (1/s) of the one-step
map's Jacobian over a settled drive period (:func:`jaxworm.engine.stability.growth_rates`) at 0.5,
1.0, 1.1, 1.25 and 1.4 times the critical step. Writes ``stability.csv`` and ``stability.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from jaxworm.engine import xla_flags

xla_flags.configure()

import jaxworm  # noqa: E402
from jaxworm.engine import stability, timestep  # noqa: E402
from jaxworm.physics import model as mdl  # noqa: E402
from jaxworm.physics.factors import apply_factors  # noqa: E402

#: (name, factors, direction, load N, frequency Hz): a point near each design's peak.
CASES = (
    ("prototype", {}, "push", 500.0, 135.0),
    ("prototype", {}, "pull", 300.0, 150.0),
    ("nut diameter 1.3", {"nut_diameter": 1.3}, "push", 500.0, 130.0),
    ("stator diameter 1.5", {"stator_diameter": 1.5}, "push", 300.0, 80.0),
    ("stack length 1.6", {"stack_length": 1.6}, "push", 500.0, 100.0),
    ("stack diameter 1.5", {"stack_diameter": 1.5}, "push", 700.0, 120.0),
    ("coupler wire 0.6", {"coupler_wire_diameter": 0.6}, "push", 300.0, 135.0),
    ("housing wall 0.5", {"housing_thickness": 0.5}, "pull", 300.0, 150.0),
    ("nut diameter 1.2", {"nut_diameter": 1.2}, "push", 700.0, 83.1),
)
FACTORS = (0.5, 1.0, 1.1, 1.25, 1.4)


def exact_linear_limit(m) -> float:
    """The largest h at which 4 I - h^2 K~ - 2 h C~ is positive definite (bisection to 1e-6)."""
    k, c = (np.asarray(a) for a in mdl.stiffness_matrices(m, lag=True))
    mass = np.asarray(mdl.inertias(m))
    s = 1.0 / np.sqrt(np.outer(mass, mass))
    kt, ct = k * s, c * s
    eye = np.eye(len(k))

    def stable(h):
        return np.linalg.eigvalsh(4.0 * eye - h * h * kt - 2.0 * h * ct).min() > 0.0

    lo = float(timestep.critical_time_step(m))
    hi = 2.0 * lo
    while stable(hi):
        hi *= 2.0
    while hi - lo > 1e-6 * lo:
        lo, hi = ((lo + hi) / 2, hi) if stable((lo + hi) / 2) else (lo, (lo + hi) / 2)
    return lo


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/engine"))
    args = ap.parse_args(argv)
    import pandas as pd

    rows = []
    for name, factors, direction, load, freq in CASES:
        t0 = time.perf_counter()
        m = jaxworm.derive(apply_factors(jaxworm.PROTOTYPE, factors), direction)
        crit = float(timestep.critical_time_step(m))
        rates = stability.growth_rates(m, load, freq, [f * crit for f in FACTORS])
        rows.append({"design": name, "direction": direction, "load_N": load, "frequency_Hz": freq,
                     "critical_step_s": crit, "exact_linear_limit_s": exact_linear_limit(m),
                     **{f"growth_at_{f:g}x_per_s": r for f, r in zip(FACTORS, rates, strict=True)}})
        print(f"{name} {direction}: critical {crit:.4g} s, growth {', '.join(f'{r:.3g}' for r in rates)} /s "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    frame = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out / "stability.csv", index=False, float_format="%.6g")
    lines = ["# The critical step against the exact linear limit and real runs", "",
             "Made by `python scripts/check_stability.py`. The critical step is Gershgorin's row-sum bound on "
             "the model's stiffest linear system (the stack face at (1 + eps) k_face: the stack's stiffness "
             "follows the face load of the step before, `jaxworm.physics.model.face_lag_gain`); the exact "
             "linear limit is where 4 I - h^2 K~ - 2 h C~ of that system stops "
             "being positive definite. Growth: the largest ln(rho) / dt of the one-step map's Jacobian over "
             "a settled drive period at the given multiple of the critical step (1/s). Equal growth at 0.5x "
             "and 1x is physical; rates of 1e4 /s and more are a numerical mode.", "",
             "| design | dir | load N | f Hz | critical us | exact linear us | ratio | "
             + " | ".join(("growth " if i == 0 else "") + f"{f:g}x" for i, f in enumerate(FACTORS)) + " |",
             "|" + "---|" * (7 + len(FACTORS))]
    for r in rows:
        g = [r[f"growth_at_{f:g}x_per_s"] for f in FACTORS]
        lines.append(f"| {r['design']} | {r['direction']} | {r['load_N']:g} | {r['frequency_Hz']:g} | "
                     f"{r['critical_step_s'] * 1e6:.3f} | {r['exact_linear_limit_s'] * 1e6:.3f} | "
                     f"{r['exact_linear_limit_s'] / r['critical_step_s']:.3f} | " + " | ".join(f"{x:.3g}" for x in g)
                     + " |")
    (args.out / "stability.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out / 'stability.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
