"""vtwm: the visuo-tactile world model (issue 6)."""
