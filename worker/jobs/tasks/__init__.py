"""The built-in job kinds: ``index-add``, ``synthesis`` and ``correction`` (production) and
``noop`` / ``sleep`` (diagnostics)."""

from worker.jobs.tasks import correction, diagnostic, index_add, synthesis

__all__ = ["correction", "diagnostic", "index_add", "synthesis"]
