"""collision stage of hrieval."""
