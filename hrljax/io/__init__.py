"""Input/output: the persistent compilation cache (and later checkpoints, logging, rendering)."""
