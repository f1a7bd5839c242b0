"""viz: Rerun views of episodes and rollouts. Imported only where something is shown."""
