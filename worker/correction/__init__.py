"""Kinect posture correction: reliability, GP spatial prior, per-frame reconstruction (thesis Ch. 5)."""
