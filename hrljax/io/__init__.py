"""Input/output: the persistent compilation cache, checkpoints with integrity manifests, run
records (`config.json`, `metrics.jsonl`, TensorBoard), finding runs on disk (`.runs`) and the
run lock."""
