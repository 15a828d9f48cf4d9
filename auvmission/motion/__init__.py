"""Whether a leg is flyable: the one declaration of every vehicle limit (:mod:`.limits`), the
planners' state and motion checks (:mod:`.constraints`, with :mod:`.prefilter` and the compiled
:mod:`.kernels`), leg geometry (:mod:`.legs`), turning manoeuvres (:mod:`.turns`), the seafloor
within the drift radius (:mod:`.corridor`), transits to and from the survey (:mod:`.routing`)
and the field geometry: operating area, no-go zones, navigation drift (:mod:`.field`)."""
