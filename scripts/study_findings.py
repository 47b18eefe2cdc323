"""Numbers behind results/README.md: each paper finding of section 5 measured on the study's CSVs.

    python scripts/study_findings.py [results/study]

For every figure: per load, the power density at the prototype (factor 1.0), its maximum over the
factor and where it lies, the values at the ends of the range, and how many rows are not ``ok``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd


def summarize(folder: Path) -> str:
    out = []
    for csv in sorted(folder.glob("fig*.csv")):
        df = pd.read_csv(csv)
        factor = df["factor"].iloc[0]
        out.append(f"## {csv.stem} ({factor})")
        for load, sub in df.groupby("load_N"):
            ok = sub[sub["status"] != "infeasible"]
            pdk = ok["power_density_W_per_kg"]
            best = ok.loc[pdk.idxmax()]
            flagged = (ok["status"] != "ok").sum()
            if factor == "tube_material":
                vals = ", ".join(f"{r.factor_value} {r.power_density_W_per_kg:.3f}" for r in ok.itertuples())
                out.append(f"  {load:g} N: {vals} W/kg; power {', '.join(f'{p:.3f}' for p in ok['power_W'])} W")
                continue
            x = ok["factor_value"].astype(float)
            proto = ok[abs(x - 1.0) < 1e-9]
            p0 = float(proto["power_density_W_per_kg"].iloc[0]) if len(proto) else float("nan")
            w0 = float(proto["power_W"].iloc[0]) if len(proto) else float("nan")
            first, last = ok.iloc[0], ok.iloc[-1]
            out.append(
                f"  {load:g} N: at 1.0 {p0:.3f} W/kg ({w0:.3f} W); max {best.power_density_W_per_kg:.3f} W/kg at "
                f"{float(best.factor_value):g} ({best.power_W:.3f} W, {best.best_frequency_Hz:.0f} Hz); "
                f"{float(first.factor_value):g}: {first.power_density_W_per_kg:.3f} W/kg {first.power_W:.3f} W; "
                f"{float(last.factor_value):g}: {last.power_density_W_per_kg:.3f} W/kg {last.power_W:.3f} W; "
                f"mass {first.mass_kg:.3f}..{last.mass_kg:.3f} kg; {flagged} not ok "
                f"({', '.join(f'{float(v):g}' for v in ok[ok['status'] != 'ok']['factor_value'])})")
    return "\n".join(out)


if __name__ == "__main__":
    print(summarize(Path(sys.argv[1] if len(sys.argv) > 1 else "results/study")))
