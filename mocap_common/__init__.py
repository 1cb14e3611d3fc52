"""What every engine shares: model bundle I/O, progress bars and thread settings."""
