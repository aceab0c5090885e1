"""qftrack odometry package."""
