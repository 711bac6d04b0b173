"""live stage of hrieval."""
