"""Wire formats of mocap-service as pydantic models and exported JSON Schemas.

The domain core (:mod:`motion`) never imports this package; its readers validate on their own.
"""

from schemas.kinect import (
    SCHEMA_PATH,
    KinectFrame,
    KinectRecording,
    export_schema,
    frame_json_schema,
    schema_text,
)

__all__ = [
    "SCHEMA_PATH",
    "KinectFrame",
    "KinectRecording",
    "export_schema",
    "frame_json_schema",
    "schema_text",
]
