"""Write the tuned paper-law baselines of training/results/ (default) and training/results/long/
into tdcr_twin/control/paper_baselines.json, which ``tdcr_twin.control.baselines`` reads
(``BASELINES``).

    .venv/bin/python training/write_baselines.py
"""

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"default": ROOT / "training/results/baselines.json", "long": ROOT / "training/results/long/baselines.json"}


def rounded(x):
    return [float(f"{v:.4g}") for v in x]


def table() -> dict:
    """The BASELINES table from the tuning results (gains to four significant digits)."""
    out = {}
    for robot, path in SOURCES.items():
        b = json.loads(path.read_text())
        f = b["fuzzy"]
        out[robot] = {
            "fixed": rounded(b["fixed"]["gains"]),
            "fuzzy": {"ranges": {k: [rounded(f[k][0]), rounded(f[k][1])] for k in ("kp", "ki", "kd")},
                      "e_scale_m": float(f"{f['e_scale_m']:.4g}"), "edot_scale_m_s": float(f"{f['edot_scale_m_s']:.4g}")},
        }
    return out


def main():
    target = ROOT / "tdcr_twin/control/paper_baselines.json"
    target.write_text(json.dumps(table(), indent=1) + "\n")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
