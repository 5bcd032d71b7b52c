"""controlbasis."""
