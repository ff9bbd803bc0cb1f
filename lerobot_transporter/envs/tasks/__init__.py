"""Ravens tasks, one module each, on the shared ``Task`` base.

Every module of this package that defines ``Task`` subclasses with a ``name`` is found
automatically: ``TASKS`` maps each task name (the ``--env.task`` value and the gymnasium
id suffix) to its class. Importing this package imports no simulator.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

from .base import Task


def _discover() -> dict[str, type[Task]]:
    found: dict[str, type[Task]] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_") or info.name == "base":
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if issubclass(cls, Task) and cls.__module__ == module.__name__ and cls.name:
                if cls.name in found and found[cls.name] is not cls:
                    raise RuntimeError(f"task name {cls.name!r} defined twice ({found[cls.name]} and {cls})")
                found[cls.name] = cls
    return dict(sorted(found.items()))


TASKS: dict[str, type[Task]] = _discover()


def get_task_class(name: str) -> type[Task]:
    """The task class registered as ``name``; a clear error lists the valid names."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"task: unknown task {name!r}; expected one of: {', '.join(TASKS)}") from None


__all__ = ["TASKS", "Task", "get_task_class"]
