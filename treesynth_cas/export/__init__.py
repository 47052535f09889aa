"""A solution taken to other tools: URDF (:mod:`.urdf`), MJCF (:mod:`.mjcf`), both on the
body tree of :mod:`.bodies`, and Denavit-Hartenberg tables (:mod:`.dh`)."""
