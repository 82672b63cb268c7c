"""Searches over closed-loop runs: ``workbench fit`` (a study's unstated parameters against
targets) and ``workbench tune`` (each controller family's best energy at each deviation budget,
beside the clairvoyant frontier). Both evaluate candidates as ordinary, content-addressed study
runs through one path (:mod:`workbench.search.candidates`), so either resumes when killed."""
