"""The family of Kinect noise models the corrector trains and is checked on (issue 14).

:mod:`.families` names every family, the axis it varies and the real data that motivated it;
:mod:`.silhouette` is the depth-buffer occlusion model; :mod:`.jitter` the jitter spectra
measured on MSR Action3D and UTKinect.
"""
