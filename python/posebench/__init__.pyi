# Type stubs of the posebench package (python/posebench/__init__.py).
from os import PathLike
from typing import Any, Dict, NamedTuple, Union

import numpy as np

from ._core import DataError as DataError
from ._core import Index as Index
from ._core import SearchError as SearchError
from ._core import Stream as Stream
from ._core import __version__ as __version__
from ._core import methods as methods
from ._core import simd_level as simd_level

class Database(NamedTuple):
    features: np.ndarray
    frames: np.ndarray
    manifest: Dict[str, Any]
    queries: Dict[str, Dict[str, Any]]

def load_database(path: Union[str, PathLike[str]], with_queries: bool = True) -> Database: ...
