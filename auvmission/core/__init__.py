"""The foundation every other part stands on: one exception hierarchy (:mod:`.errors`), atomic
output (:mod:`.io`), coordinate reference systems (:mod:`.geo`) and the bounds on every size that
grows with the input (:mod:`.bounds`). Imports nothing else of the package."""
