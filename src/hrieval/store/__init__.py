"""store stage of hrieval."""
