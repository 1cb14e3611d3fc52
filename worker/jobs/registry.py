"""Task registry: job kind → the task function, its parameters model and its limits.

A task is ``func(ctx, params) -> dict | None``: ``ctx`` is a
:class:`worker.jobs.context.TaskContext` (progress, cancellation checks, the folder to write
result files into), ``params`` an instance
of the kind's pydantic model, already validated at submission. The returned dict (JSON-able,
small) is kept on the job record as its summary.

Worker processes are started with *spawn*, so a registry is filled by importing modules:
the built-in kinds live in :mod:`worker.jobs.tasks`, and extra modules (tests, plug-ins) are
named by their import path and imported in each worker (``task_modules``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from pydantic import BaseModel, ValidationError

from worker.jobs.errors import InvalidJobParametersError, UnknownJobKindError

if TYPE_CHECKING:
    from worker.jobs.context import TaskContext

P = TypeVar("P", bound=BaseModel)
TaskFunc = Callable[["TaskContext", Any], "dict[str, Any] | None"]

BUILTIN_TASK_MODULES = ("worker.jobs.tasks",)
"""Imported by every worker: they register the production kinds."""


@dataclass(frozen=True)
class TaskSpec:
    """What the machinery knows of one job kind.

    Attributes
    ----------
    kind : str
        The name clients use (``POST /v1/jobs/{kind}``).
    func : callable
        ``func(ctx, params)``.
    parameters : type[BaseModel]
        Validates the parameters at submission (and again in the worker).
    time_limit_s : float
        Longest run of one attempt; past it the attempt fails (and is retried).
    max_attempts : int
        Runs (first one included) before the job is dead.
    backoff_base_s, backoff_max_s : float
        The wait before retry ``n`` is ``min(backoff_max_s, backoff_base_s * 2 ** (n - 1))``.
    interruptible : bool
        Whether a time limit or a cancellation may interrupt the task at any Python bytecode
        (an asynchronous exception in its thread). When ``False`` the task only stops at its own
        ``ctx.progress()`` / ``ctx.check()`` calls.
    description : str
    """

    kind: str
    func: TaskFunc
    parameters: type[BaseModel]
    time_limit_s: float = 600.0
    max_attempts: int = 3
    backoff_base_s: float = 2.0
    backoff_max_s: float = 300.0
    interruptible: bool = True
    description: str = ""

    def backoff_s(self, attempt: int) -> float:
        """Seconds to wait after failed attempt number ``attempt`` (1-based)."""
        return float(min(self.backoff_max_s, self.backoff_base_s * 2 ** max(0, attempt - 1)))

    def validate(self, parameters: Any, *, index: int | None = None) -> dict[str, Any]:
        """The parameters, validated and normalised to JSON-able values."""
        try:
            model = self.parameters.model_validate(parameters if parameters is not None else {})
        except ValidationError as exc:
            errors = [
                {"loc": list(e["loc"]), "msg": e["msg"], "type": e["type"]}
                for e in exc.errors(include_url=False, include_context=False, include_input=False)
            ]
            reason = "; ".join(
                f"{'.'.join(map(str, e['loc'])) or '(root)'}: {e['msg']}" for e in errors
            )
            raise InvalidJobParametersError(self.kind, reason, errors=errors, index=index) from None
        return model.model_dump(mode="json")


class TaskRegistry:
    """Job kinds by name."""

    def __init__(self) -> None:
        self._specs: dict[str, TaskSpec] = {}
        self._loaded: set[str] = set()

    def register(self, spec: TaskSpec) -> TaskSpec:
        if not spec.kind or len(spec.kind) > 64:
            raise ValueError(f"a job kind is 1 to 64 characters: {spec.kind!r}")
        if spec.max_attempts < 1 or spec.time_limit_s <= 0:
            raise ValueError(f"{spec.kind}: max_attempts >= 1 and time_limit_s > 0")
        existing = self._specs.get(spec.kind)
        if existing is not None and existing.func is not spec.func:
            raise ValueError(f"job kind {spec.kind!r} is already registered")
        self._specs[spec.kind] = spec
        return spec

    def task(
        self,
        kind: str,
        *,
        parameters: type[P],
        time_limit_s: float = 600.0,
        max_attempts: int = 3,
        backoff_base_s: float = 2.0,
        backoff_max_s: float = 300.0,
        interruptible: bool = True,
    ) -> Callable[[Callable[[TaskContext, P], dict[str, Any] | None]], TaskSpec]:
        """Decorator form of :meth:`register`; the docstring becomes the description."""

        def decorate(func: Callable[[TaskContext, P], dict[str, Any] | None]) -> TaskSpec:
            return self.register(
                TaskSpec(
                    kind=kind,
                    func=func,
                    parameters=parameters,
                    time_limit_s=time_limit_s,
                    max_attempts=max_attempts,
                    backoff_base_s=backoff_base_s,
                    backoff_max_s=backoff_max_s,
                    interruptible=interruptible,
                    description=(func.__doc__ or "").strip().split("\n")[0],
                )
            )

        return decorate

    def get(self, kind: str) -> TaskSpec:
        try:
            return self._specs[kind]
        except KeyError:
            raise UnknownJobKindError(kind, self.kinds()) from None

    def kinds(self) -> list[str]:
        return sorted(self._specs)

    def __contains__(self, kind: object) -> bool:
        return kind in self._specs

    def __iter__(self) -> Iterator[TaskSpec]:
        return iter(self._specs[k] for k in self.kinds())

    def load(self, modules: Iterable[str]) -> TaskRegistry:
        """Import task modules (each registers its kinds on import); returns ``self``."""
        for name in modules:
            if name not in self._loaded:
                importlib.import_module(name)
                self._loaded.add(name)
        return self


REGISTRY = TaskRegistry()
"""The process-wide registry the built-in and plug-in task modules register into."""


def default_registry(task_modules: Iterable[str] = ()) -> TaskRegistry:
    """:data:`REGISTRY` with the built-in kinds and ``task_modules`` loaded."""
    return REGISTRY.load([*BUILTIN_TASK_MODULES, *task_modules])
