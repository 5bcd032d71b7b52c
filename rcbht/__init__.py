"""rcbht."""
