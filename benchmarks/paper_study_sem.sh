#!/usr/bin/env bash
# docs/paper_study_sem.md and benchmarks/results/paper_study_compare.json from the studies'
# CSVs under docs/ (each made by benchmarks/paper_study.py; the module docstring has the
# variant options). The paragraphs before the studies' table are benchmarks/paper_study_sem_notes.md.
set -euo pipefail
cd "$(dirname "$0")/.."
python benchmarks/paper_study_compare.py --reference docs/paper_study_hex8 \
    --every-depth docs/paper_study --every-depth-label "order 3, 3 m, Rayleigh" \
    --variants docs/paper_study docs/paper_study_n3_h3_constant_q \
        docs/paper_study_n4_h3_constant_q docs/paper_study_n3_h3_rayleigh_r1 \
        docs/paper_study_n4_h2p3_rayleigh \
    --labels "order 3, 3 m, Rayleigh" "order 3, 3 m, constant Q" "order 4, 3 m, constant Q" \
        "order 3, 3 m, Rayleigh, 1 s records" "order 4, 2.3 m, Rayleigh, soil without beta K" \
    --tails benchmarks/results/greens_tail_paper_n3.json \
        benchmarks/results/greens_tail_h13_sem.json \
    --notes-file benchmarks/paper_study_sem_notes.md
