"""report stage of hrieval."""
