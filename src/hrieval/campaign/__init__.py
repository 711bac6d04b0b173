"""campaign stage of hrieval."""
