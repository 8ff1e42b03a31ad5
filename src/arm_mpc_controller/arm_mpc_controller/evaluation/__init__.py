"""Evaluation of recorded runs: metrics (summary.json), the paper's table (summary.md) and figures."""
