"""The seafloor: bathymetry rasters (:mod:`.bathymetry`), what they can resolve
(:mod:`.resolution`), synthetic sites with known terrain (:mod:`.synthetic`) and the geometric
and learned features computed from them (:mod:`.features`)."""
