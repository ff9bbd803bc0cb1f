"""Ravens tasks, one module each, on the shared ``Task`` base.

``TASKS`` maps each task name (the ``--env.task`` value and the gymnasium id suffix) to
its class. Importing this package imports no simulator.
"""

from __future__ import annotations

from .base import Task
from .block_insertion import BlockInsertion, BlockInsertionSixDof, BlockInsertionTranslation

TASKS: dict[str, type[Task]] = {
    cls.name: cls
    for cls in (
        BlockInsertion,
        BlockInsertionTranslation,
        BlockInsertionSixDof,
    )
}


def get_task_class(name: str) -> type[Task]:
    """The task class registered as ``name``; a clear error lists the valid names."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"task: unknown task {name!r}; expected one of: {', '.join(sorted(TASKS))}") from None


__all__ = ["TASKS", "Task", "get_task_class"]
