"""Evaluating trained agents: loading runs (:mod:`.runs`), compiled safety / security /
generalisation sweeps (:mod:`.sweep`) and their figures (:mod:`.plots`)."""
