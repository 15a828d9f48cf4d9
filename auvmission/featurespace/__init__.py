"""The feature space a survey explores: its Mahalanobis geometry, pool and clusters
(:mod:`.space`), the farthest-first reward (:mod:`.reward`), the paper's path metrics
(:mod:`.metrics`) and the held-out fits a plan is judged on (:mod:`.heldout`)."""
