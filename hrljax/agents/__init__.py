"""Learning agents: shared plumbing in `hrljax.agents.common`, one subpackage per algorithm."""
