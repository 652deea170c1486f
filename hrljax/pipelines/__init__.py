"""Multi-stage pipelines behind `make train` (e.g. `.orchard`: workers, then managers, then a table)."""
