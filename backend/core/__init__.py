"""Settings and security."""
