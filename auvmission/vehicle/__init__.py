"""The vehicle: its profile and limits read from ``vehicles/*.toml`` (:mod:`.profile`), its
imaging payload (:mod:`.payload`) and its dive time and energy against the battery
(:mod:`.energy`)."""
