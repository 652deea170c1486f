"""Evaluating trained agents: loading runs (`.runs`), compiled safety / security /
generalisation sweeps (`.sweep`) and their figures (`.plots`)."""
