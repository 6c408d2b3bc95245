"""The radar person tracker's parts: CFAR detection, clustering into people, the constant-velocity
Kalman filter, multi-target track management and standard tracking scores."""
