"""Rebuild BENCHMARKS.md from benchmarks/results/*.md (each written by its
benchmark script together with the command that produced it).

    python benchmarks/assemble.py
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RES = ROOT / "benchmarks" / "results"
SECTIONS = (("hinf_time", "H∞ synthesis time, paper design (issue #2)"), ("hinf", "H∞ synthesis (issue #2)"), ("mu", "μ bounds and D-K iteration (issue #3)"),
            ("dk", "D-K iteration vs dkpy, one run (issue #16)"),
            ("mu_interval", "μ certified on [0, ∞) between grid points (issue #16)"),
            ("sim", "Closed-loop simulator (issue #4)"), ("tune", "Tuning batch jobs (issue #5)"),
            ("tune_relaxed", "Relaxed casadi/IPOPT tuning (issue #5)"),
            ("handover", "Hybrid hand-over and supervisor options (issue #13)"),
            ("discrete", "Discrete γ of the implemented controller (issue #16)"),
            ("truth", "Truth plants beyond the model, μ in the time domain (issue #14)"))


def main():
    parts = [(RES / "summary.md").read_text()]
    for name, title in SECTIONS:
        f = RES / f"{name}.md"
        if not f.exists():
            continue
        t = re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + 1) + " ", f.read_text(), flags=re.M)
        t = t.replace("](tune_", "](benchmarks/results/tune_")
        parts.append(f"## {title}\n\nSource: `benchmarks/results/{name}.md`.\n\n{t.strip()}\n")
    (ROOT / "BENCHMARKS.md").write_text("\n".join(parts))


if __name__ == "__main__":
    main()
