"""Verification of planned trajectories: exact kinematic extremes, torque with an error
bound between samples (``planners.verification.exact``), and the report a user reads
(``planners.check``, ``planners.verification.report``)."""
