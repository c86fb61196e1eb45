"""The time-optimal machinery behind ``planners.time_optimal``: constraint coefficients,
gridpoints, TOPP-RA's passes, the time law, verification repairs and the third order
(see ``planners.topp.planner`` for the map)."""
