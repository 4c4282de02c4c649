"""The RFNN planner compiled with numba: scene queries (`geometry`), network and EKF
(`network`), the rollout over every start (`rollout`). Each is the scalar twin of a NumPy
module of `mjnav.planning.rfnn`, tested against it."""
