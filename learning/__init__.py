"""qftrack learning package."""
