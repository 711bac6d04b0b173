"""server stage of hrieval."""
