"""Write the tuned baselines of training/results/ (default) and training/results/long/ into
tdcr_twin/control/baselines.py (the BASELINES table).

    .venv/bin/python training/write_baselines.py
"""

import json
import pprint
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"default": ROOT / "training/results/baselines.json", "long": ROOT / "training/results/long/baselines.json"}


def rounded(x):
    return [float(f"{v:.4g}") for v in x]


def main():
    table = {}
    for robot, path in SOURCES.items():
        b = json.loads(path.read_text())
        f = b["fuzzy"]
        table[robot] = {
            "fixed": rounded(b["fixed"]["gains"]),
            "fuzzy": {"ranges": {k: (rounded(f[k][0]), rounded(f[k][1])) for k in ("kp", "ki", "kd")},
                      "e_scale_m": float(f"{f['e_scale_m']:.4g}"), "edot_scale_m_s": float(f"{f['edot_scale_m_s']:.4g}")},
        }
    target = ROOT / "tdcr_twin/control/baselines.py"
    text = target.read_text()
    literal = pprint.pformat(table, width=110, sort_dicts=False)
    text = re.sub(r"^BASELINES = .*?(?=\n\nCONTROLLERS)", lambda m: "BASELINES = " + literal, text, flags=re.S | re.M)
    target.write_text(text)
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
