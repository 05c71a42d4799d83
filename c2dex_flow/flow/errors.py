"""Errors the engine raises; each carries a one-line message that names the file and the problem."""


class PipelineError(ValueError):
    """Bad pipeline definition or command-line override (one line: file, key, problem)."""


class TaskError(RuntimeError):
    """A task function failed; the message names the task and the sequence."""


class DamagedArtifact(RuntimeError):
    """An artifact whose files no longer match the digests in its manifest."""
