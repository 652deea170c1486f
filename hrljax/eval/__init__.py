"""Evaluating trained agents: compiled safety / security / generalisation sweeps (`.sweep`),
whole-episode metrics (`.episodes`), the control study's metrics (`.control_metrics`), bootstrap
intervals (`.stats`) and figures (`.plots`). Loading a run is `hrljax.agents.runs`."""
