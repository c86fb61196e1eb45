"""The optimal-control planner behind ``planners.optimal``: the NLP's transcription, its
phases, the warm start and the verification of the result."""
