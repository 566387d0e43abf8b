"""scikit-learn's estimator protocol for the surrogates, without importing scikit-learn.

The surrogates follow scikit-learn's conventions: every ``__init__`` argument is a parameter,
stored as given and read back by :meth:`Estimator.get_params`, changed by
:meth:`Estimator.set_params`, so that ``sklearn.base.clone`` copies a model unfitted and
``sklearn.utils.validation.check_is_fitted`` tells a fitted one (``__sklearn_is_fitted__``).  The
protocol is duck-typed; inheriting ``sklearn.base.BaseEstimator`` for it would import scikit-learn
with every model, which takes a second (it imports ``scipy.stats``): a quarter of what ``roa query``
takes for 1,000,000 points.  scikit-learn is imported only where it asks for the tags.
"""

from __future__ import annotations

import inspect

__all__ = ["Estimator", "NotFittedError"]


class NotFittedError(ValueError, AttributeError):
    """A query on a surrogate that has not been fitted (a ``ValueError`` and an ``AttributeError``, as
    scikit-learn's ``NotFittedError`` is)."""


class Estimator:
    """``get_params`` / ``set_params`` / ``repr`` of an estimator whose parameters are its ``__init__``'s arguments."""

    @classmethod
    def _get_param_names(cls) -> list[str]:
        """The parameters' names, sorted: the keyword arguments of ``__init__``."""
        init = cls.__init__
        if init is object.__init__:
            return []
        names = []
        for p in inspect.signature(init).parameters.values():
            if p.name == "self" or p.kind == p.VAR_KEYWORD:
                continue
            if p.kind == p.VAR_POSITIONAL:
                raise RuntimeError(f"{cls.__name__}.__init__ takes *{p.name}: an estimator's parameters are named")
            names.append(p.name)
        return sorted(names)

    def get_params(self, deep: bool = True) -> dict:
        """The parameters, ``{name: value}`` (with ``deep``, an estimator-valued one's as ``name__sub`` too)."""
        out = {}
        for name in self._get_param_names():
            value = getattr(self, name)
            if deep and hasattr(value, "get_params") and not isinstance(value, type):
                out.update((f"{name}__{k}", v) for k, v in value.get_params().items())
            out[name] = value
        return out

    def set_params(self, **params) -> "Estimator":
        """Set parameters by name (``name__sub`` for an estimator-valued one's); returns ``self``.

        Raises
        ------
        ValueError
            Naming a parameter the estimator does not have, and those it has.
        """
        if not params:
            return self
        valid = self.get_params(deep=True)
        nested: dict[str, dict] = {}
        for key, value in params.items():
            name, sep, sub = key.partition("__")
            if name not in valid:
                raise ValueError(f"invalid parameter {name!r} for estimator {type(self).__name__}; its parameters "
                                 f"are {self._get_param_names()}")
            if sep:
                nested.setdefault(name, {})[sub] = value
            else:
                setattr(self, name, value)
                valid[name] = value
        for name, sub in nested.items():
            valid[name].set_params(**sub)
        return self

    def __sklearn_tags__(self):
        """scikit-learn's default tags of an estimator (asked by ``check_is_fitted``; scikit-learn is loaded then)."""
        from sklearn.utils import Tags, TargetTags

        return Tags(estimator_type=None, target_tags=TargetTags(required=False))

    def __repr__(self) -> str:
        defaults = {name: p.default for name, p in inspect.signature(type(self).__init__).parameters.items()}
        shown = []
        for name, value in self.get_params(deep=False).items():
            default = defaults.get(name, inspect.Parameter.empty)
            if value is default or (type(value) is type(default) and repr(value) == repr(default)):
                continue
            shown.append(f"{name}={value!r}")
        return f"{type(self).__name__}({', '.join(shown)})"
