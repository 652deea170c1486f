"""Classical control beside the learning agents: PID policies, Ziegler–Nichols, gradient tuning
(the control study, docs/studies/control.md)."""
