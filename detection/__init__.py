"""qftrack detection package."""
