"""The experiment drivers: the paper's reproduction (:mod:`.reproduce`), the refinement
studies of ``cmpm verify`` (:mod:`.verification`) and the basis × recovery × integration
comparison (:mod:`.study`).  A method combination is named one way everywhere:
:class:`~cmpm.experiments.methods.Method`."""
