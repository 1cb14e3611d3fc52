"""Kinect posture correction: reliability, GP prior, per-frame reconstruction (thesis Ch. 5)."""
