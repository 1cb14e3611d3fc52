"""Jobs as database records, a local lease-based worker and a Dramatiq scale-out path."""
