"""A mission as a vehicle flies it: waypoints with vertical modes, speeds and tolerances
(:mod:`.model`), and the findings of the checks made on it (:mod:`.findings`)."""
