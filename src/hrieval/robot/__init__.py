"""robot stage of hrieval."""
