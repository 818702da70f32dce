"""Reference trajectories for the output point, with analytic first and second derivatives."""
from ismc.references.trajectories import (Circle, FigureEight, Line, Reference, REFERENCES, feasibility_line,
                                          make_reference)
# registers the tabulated kind (waypoints, samples, functions, files) with the trajectories'
# tables; imported here, not by trajectories, so editing it recompiles no kernel
from ismc.references.tabulated import Tabulated  # noqa: E402

__all__ = ["Circle", "FigureEight", "Line", "Reference", "REFERENCES", "Tabulated", "feasibility_line",
           "make_reference"]
