"""fps_coords: the coordinate system of a robotic Focal Plane System (SDSS-V FPS).

Pure numpy + pyerfa; never imports rclpy. Every transform of the paper (Sandford et al.,
"The SDSS-V FPS coordinate systems") forward and inverse, vectorised, degrees / mm / pixels:

========================  ===========================================================
edge                      forward / inverse
========================  ===========================================================
ICRS <-> observed         :func:`icrs_to_observed` / :func:`observed_to_icrs`
observed <-> field        :func:`observed_to_field` / :func:`field_to_observed`
field <-> focal plane     :func:`field_to_focal` / :func:`focal_to_field`
focal plane <-> wok       :func:`focal_to_wok` / :func:`wok_to_focal`
wok <-> tangent           :func:`wok_to_tangent` / :func:`tangent_to_wok`
tangent <-> guide CCD     :func:`tangent_to_guide` / :func:`guide_to_tangent`
positioner <-> tangent    :func:`positioner_to_tangent` / :func:`tangent_to_positioner`
========================  ===========================================================

Every function returns a tuple: the output coordinates first, then a per-point boolean flag
(``ok``, ``reachable`` or ``on_chip``). Configuration and programmer errors raise
:class:`FPSError` subclasses. :class:`Instrument` holds a site's metrology and converts between
any two frames in one call.
"""

from .calibration import FIBERS, load_metrology
from .collision import CollisionModel, Conflict, segment_distance
from .errors import CalibrationError, ConfigurationError, FPSError, InputError
from .field import field_to_observed, observed_to_field
from .focal import field_to_focal, focal_to_field
from .guide import guide_to_tangent, tangent_to_guide
from .iers import IERSRangeWarning
from .instrument import FRAMES, Instrument, Observation
from .paths import PathPlan, PathStatus, max_arm_speed, plan_fold, plan_paths, sample_interval, verify_path
from .positioner import positioner_to_tangent, tangent_to_positioner
from .sites import Site, get_site
from .sky import AstrometryContext, Boresight, boresight, icrs_to_observed, observed_to_icrs
from .tangent import tangent_to_wok, wok_to_tangent
from .wavelength import WAVELENGTHS
from .wok import focal_to_wok, wok_to_focal

__version__ = "0.1.0"

__all__ = [
    "AstrometryContext", "Boresight", "CalibrationError", "CollisionModel", "Conflict", "segment_distance", "ConfigurationError", "FIBERS", "FPSError", "FRAMES",
    "IERSRangeWarning", "InputError", "Instrument", "Observation", "Site", "WAVELENGTHS", "boresight",
    "field_to_focal", "field_to_observed", "focal_to_field", "focal_to_wok", "get_site", "guide_to_tangent",
    "icrs_to_observed", "load_metrology", "observed_to_field", "observed_to_icrs", "positioner_to_tangent",
    "tangent_to_guide", "tangent_to_positioner", "tangent_to_wok", "wok_to_focal", "wok_to_tangent",
    "PathPlan", "PathStatus", "max_arm_speed", "plan_fold", "plan_paths", "sample_interval", "verify_path",
]
