"""perception stage of hrieval."""
