"""Training and test data (filled by the data issue)."""
