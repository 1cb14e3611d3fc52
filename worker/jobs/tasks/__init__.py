"""The built-in job kinds: ``index-add`` (production) and ``noop`` / ``sleep`` (diagnostics)."""

from worker.jobs.tasks import diagnostic, index_add

__all__ = ["diagnostic", "index_add"]
