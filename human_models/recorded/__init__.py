"""Load recorded reaches (CSV, the package's ``.npz``, C3D motion capture) and fit a layout to them.

`load_recorded` reads a file into a `ReachDataset`. With ``layout=`` the reaches are checked against
that layout; without one, `fit_layout` builds one from the data (targets at the mean end points).
Positions are converted to metres (``units``); times are seconds; each reach's ``t`` starts at 0
(the file's time of its first frame is kept in ``meta['t0_s']``).

The file formats are described in `human_models.recorded.csv_format` and
`human_models.recorded.c3d`; `human_models.recorded.fit` builds the fitted layout.

Errors
------
A malformed file raises `RecordedDataError` naming the file, the line (CSV, 1-based) or the field,
and what was expected; nothing is half-returned. Unknown ``units``/``format`` raise `ValueError`.
"""

from human_models.errors import RecordedDataError
from human_models.recorded.csv_format import CSV_JOINT_COLUMNS, CSV_OPTIONAL, CSV_REQUIRED
from human_models.recorded.fit import fit_layout
from human_models.recorded.load import FORMATS, Format, load_recorded
from human_models.recorded.raw import UNITS, Units

__all__ = [
    "CSV_JOINT_COLUMNS",
    "CSV_OPTIONAL",
    "CSV_REQUIRED",
    "FORMATS",
    "UNITS",
    "Format",
    "RecordedDataError",
    "Units",
    "fit_layout",
    "load_recorded",
]
