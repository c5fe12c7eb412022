"""Domain operations on the database; routes stay thin and call these."""
