"""Applications: the CLI, compare, bench, sweep and margins."""
