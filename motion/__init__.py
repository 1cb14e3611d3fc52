"""Domain core of mocap-service: formats, skeletons, kinematics and normalisation.

Arrays flow one way: ``formats`` (read) → ``kinematics`` (joint positions) →
``mapping`` (onto the common 20-joint skeleton of ``skeleton``) → ``normalise``.
Nothing in this package knows about HTTP or databases.
"""

__version__ = "0.2.0"
