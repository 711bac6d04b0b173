"""planning stage of hrieval."""
