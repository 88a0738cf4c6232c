"""The Rust extension under :mod:`otosense` (the host crate's code)."""

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_Columns = Sequence[Tuple[str, Union[npt.NDArray[np.float64], Sequence[str]]]]
_Source = Union[str, _Columns]

class InputError(ValueError):
    """Bad input: the command line's one-line message."""

    source: str
    """The file, or ``<argument>`` for columns."""
    line: Optional[int]
    """1-based line (for columns: ``row + 2``, as in their CSV file)."""
    column: Optional[int]
    """1-based column."""

class Calibration:
    @staticmethod
    def load(path: str) -> Calibration: ...
    def save(self, path: str) -> None: ...
    @property
    def id(self) -> str: ...
    @property
    def actuators(self) -> int: ...
    @property
    def levels(self) -> List[int]: ...
    def to_toml(self) -> str: ...
    def estimate_columns(
        self,
        trial: _Columns,
        zero: str = "auto",
        progress: Optional[Callable[[int], Any]] = None,
        *,
        contact_threshold_mn: Optional[float] = None,
        lever_mm: float = ...,
        admissible_radius_mm: float = ...,
        clear_margin_mm: float = ...,
        alarm_z: float = ...,
        filter: bool = True,
    ) -> Tuple[List[str], List[npt.NDArray[np.float64]], npt.NDArray[np.uint32], Dict[str, int]]: ...
    def estimate_file(
        self,
        input: str,
        output: str,
        zero: str = "auto",
        *,
        contact_threshold_mn: Optional[float] = None,
        lever_mm: float = ...,
        admissible_radius_mm: float = ...,
        clear_margin_mm: float = ...,
        alarm_z: float = ...,
        filter: bool = True,
    ) -> Dict[str, int]: ...

def calibrate(inflation: _Source, loading: _Source, geometry: Optional[str] = None) -> Calibration: ...
def evaluate_json(
    estimates: _Source,
    reference: _Source,
    calibration: Optional[Calibration] = None,
    *,
    contact_threshold_mn: Optional[float] = None,
    lever_mm: float = ...,
    admissible_radius_mm: float = ...,
    clear_margin_mm: float = ...,
    alarm_z: float = ...,
    filter: bool = True,
) -> str: ...
def status_names(words: Sequence[int]) -> List[str]: ...
