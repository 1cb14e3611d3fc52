"""Command-line interface of mocap-service (the ``mocap`` console script)."""
