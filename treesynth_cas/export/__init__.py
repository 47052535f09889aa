"""A solution taken to other tools: Denavit-Hartenberg tables (:mod:`.dh`)."""
