"""Every metric of the evaluation, one definition each (see docs/metrics.md)."""
