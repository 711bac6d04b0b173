# Type stubs for the part of numba that hrieval uses (numba ships no types).
#
# ``njit`` is typed as keeping the signature of the function it compiles: a dispatcher is called with the same
# arguments and returns what the Python function returns, so the kernels' annotations are their Python-boundary
# types. Everything else numba offers is Any.
from collections.abc import Callable
from typing import Any, TypeVar, overload

_F = TypeVar("_F", bound=Callable[..., Any])

@overload
def njit(func: _F, /) -> _F: ...
@overload
def njit(
    *,
    cache: bool = ...,
    fastmath: bool = ...,
    nogil: bool = ...,
    inline: str = ...,
    parallel: bool = ...,
    boundscheck: bool = ...,
    error_model: str = ...,
) -> Callable[[_F], _F]: ...
def prange(*args: int) -> range: ...
def __getattr__(name: str) -> Any: ...
