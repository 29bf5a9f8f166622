"""Running sweeps: the batch runner (:mod:`.runner`). Sample directions live in
:mod:`pipeline.mechanics.directions`."""
