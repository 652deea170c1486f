"""Learning agents: shared plumbing in :mod:`hrljax.agents.common`, one subpackage per algorithm."""
