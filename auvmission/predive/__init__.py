"""The pre-dive checks: the validator's replay of a mission against the bathymetry and the
vehicle (:mod:`.validate`), the export gate that writes only what passes (:mod:`.export`) and
the pilot's self-contained report (:mod:`.report`)."""
