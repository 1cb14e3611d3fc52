"""The base class of the learned models: scikit-learn's ``BaseEstimator``, typed for mypy.

``get_params``, ``set_params``, ``repr`` and :func:`sklearn.base.clone` come from scikit-learn,
which reads them off the constructor's signature: a subclass's ``__init__`` takes named
arguments only (no ``*args`` or ``**kwargs``) and stores each one, unchanged, under its own name.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Self

if TYPE_CHECKING:
    # scikit-learn has no type hints (``ignore_missing_imports``): its BaseEstimator is ``Any``
    # to mypy, and a subclass of ``Any`` would silently accept any attribute. These are the
    # parts of its interface the models use.
    class _Base:
        def get_params(self, deep: bool = True) -> dict[str, Any]: ...
        def set_params(self, **params: Any) -> Self: ...
        def __sklearn_clone__(self) -> Self: ...

else:
    from sklearn.base import BaseEstimator as _Base


class Estimator(_Base):
    """A scikit-learn estimator whose parameters are its constructor's arguments.

    ``_run_options`` names constructor arguments that change how the model runs (a progress
    bar), not what it learns: they are left out of :meth:`get_params`, hence out of the bundle
    headers and index manifests that record it, and :func:`~sklearn.base.clone` copies them
    over separately; :meth:`set_params` does not accept them.
    """

    _run_options: ClassVar[tuple[str, ...]] = ()

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The model's parameters, by name (``deep``: with those of nested estimators)."""
        params = super().get_params(deep=deep)
        for name in self._run_options:
            del params[name]
        return params

    def __sklearn_clone__(self) -> Self:
        twin = super().__sklearn_clone__()
        for name in self._run_options:
            setattr(twin, name, getattr(self, name))
        return twin
