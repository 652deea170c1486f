"""Multi-stage pipelines behind ``make train`` (e.g. :mod:`.orchard`: workers, then managers, then a table)."""
