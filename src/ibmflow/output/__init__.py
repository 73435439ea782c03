"""Output writers: summaries, snapshots, checkpoints, streams."""
