"""DNA supercoiling analysis: from magnetic-tweezer curves to rho and K3/K0.

Implements the last part of S. Neukirch, "Getting DNA twist rigidity from single
molecule experiments" (see docs/dna.md): worm-like-chain relations (:mod:`.wlc`), units
(:mod:`.units`), the ply relation phi3 (:mod:`.ply`), linear-regime detection
(:mod:`.linear_regime`), z(0) and the hat centre (:mod:`.top`), the inversion
(:mod:`.extract`) with per-force status (:mod:`.checks`) and joint uncertainties
(:mod:`.covariance`), lab input/output (:mod:`.io`, :mod:`.hdf5`, :mod:`.report`),
a synthetic-curve generator (:mod:`.synthetic`), the paper's tables (:mod:`.paper`) and
the ``extract`` command (:mod:`.cli`).  The whole-dataset entry point is
:func:`rodcont.dna.extract.extract` (not re-exported here, so that
``rodcont.dna.extract`` stays the module).
"""

from .checks import PlausibilityOptions
from .covariance import CombinedValue, SharedFit
from .errors import DataError, DNAError, ExtractionError, NoLinearRegimeError
from .extract import ExtractionResult, ForceResult, derive_parameters, solve_theta
from .io import ColumnMap, ResponseData, read_response_csv, read_response_files
from .linear_regime import DetectionOptions, LinearFit, detect_linear_regime
from .ply import CallablePhi3, Phi3, PowerLawPhi3, TablePhi3, load_phi3
from .synthetic import CurveSpec, generate_curves, write_response_csv
from .top import TopFit, fit_top

__all__ = [
    "DNAError",
    "DataError",
    "ExtractionError",
    "NoLinearRegimeError",
    "ExtractionResult",
    "ForceResult",
    "derive_parameters",
    "solve_theta",
    "ResponseData",
    "read_response_csv",
    "read_response_files",
    "ColumnMap",
    "PlausibilityOptions",
    "CombinedValue",
    "SharedFit",
    "TopFit",
    "fit_top",
    "DetectionOptions",
    "LinearFit",
    "detect_linear_regime",
    "CallablePhi3",
    "Phi3",
    "PowerLawPhi3",
    "TablePhi3",
    "load_phi3",
    "CurveSpec",
    "generate_curves",
    "write_response_csv",
]
