"""Rebuild BENCHMARKS.md from benchmarks/results/*.md (each written by its
benchmark script together with the command that produced it).

    python benchmarks/assemble.py
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RES = ROOT / "benchmarks" / "results"
SECTIONS = (("hinf_time", "H∞ synthesis time, paper design"), ("hinf", "H∞ synthesis"), ("mu", "μ bounds and D-K iteration"),
            ("dk", "D-K iteration vs dkpy, one run"),
            ("mu_interval", "μ certified on [0, ∞) between grid points"),
            ("sim", "Closed-loop simulator"), ("tune", "Tuning batch jobs"),
            ("tune_relaxed", "Relaxed casadi/IPOPT tuning"),
            ("handover", "Hybrid hand-over and supervisor options"),
            ("discrete", "Discrete γ of the implemented controller"),
            ("truth", "Truth plants beyond the model, μ in the time domain"),
            ("designs", "H∞ on the shipped general designs vs control.hinfsyn and dkpy, one run"),
            ("hinf_speed", "H∞ synthesis speed, verified, vs SB10AD and dkpy, one run"),
            ("mixed_mu", "Real and mixed μ against exact references"),
            ("linsim", "The linear closed loop of any design"),
            ("hybrid_independent", "The hybrid on an independent scenario distribution"),
            ("hybrid_plants", "The hybrid on other plants: four loops on held-out jumps"),
            ("dgk", "μ-synthesis with real parameters: D,G-K against the complex cover"),
            ("tune_ipopt", "IPOPT on the recommended design's supervisor options"),
            ("sdp_round_off", "The paper's SDP solved other ways: what moves the default controller"),
            ("tuned_heldout", "Tuned designs on the tuning job's held-out scenarios"),
            ("gm_zeros", "The reference model's zeros: a candidate beyond the tuned design"),
            ("parity", "Compiled and numpy paths of one loop definition"))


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
