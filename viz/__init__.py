"""viz: Rerun views of episodes and rollouts (issue 5). Imported only where something is shown."""
