"""``python -m schemas``: regenerate the committed JSON Schema files."""

from schemas.kinect import export_schema

print(export_schema())
