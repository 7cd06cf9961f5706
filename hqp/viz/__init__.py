"""Pictures: figures and video of a run."""
