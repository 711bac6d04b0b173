"""metrics stage of hrieval."""
