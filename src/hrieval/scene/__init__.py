"""scene stage of hrieval."""
