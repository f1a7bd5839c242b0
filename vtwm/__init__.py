"""vtwm: the visuo-tactile world model."""
