"""Callbacks for training runs that may be killed: checkpoints that are either whole or absent."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator

from stable_baselines3.common.callbacks import CheckpointCallback


@contextlib.contextmanager
def atomic_path(path: str) -> Iterator[str]:
    """Yield a temporary name beside ``path``; on success, flush it to disk and rename it to ``path``.

    ``os.replace`` is atomic on POSIX and Windows within one file system, so a reader (or a run resumed after a
    kill) sees the previous file or the new whole file under ``path``, never a partial one. On an exception the
    temporary file is removed; a SIGKILL may leave it behind under its temporary name, never under ``path``.

    :param path: the final file name
    """
    directory = os.path.dirname(os.path.abspath(path))
    temporary = os.path.join(directory, f".{os.path.basename(path)}.tmp-{os.getpid()}")
    try:
        yield temporary
        with open(temporary, "rb") as handle:
            os.fsync(handle.fileno())  # the bytes reach the disk before the name does
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(temporary)
        raise
    # the rename itself must survive a power cut too: flush the directory entry (POSIX only)
    if hasattr(os, "O_DIRECTORY"):
        descriptor = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


class AtomicCheckpointCallback(CheckpointCallback):
    """SB3's :class:`~stable_baselines3.common.callbacks.CheckpointCallback`, but each file (model zip, replay
    buffer, VecNormalize statistics) is written under a temporary name and renamed into place when complete.

    SB3's callback writes the zip in place, so a kill during a save leaves a truncated newest checkpoint that a
    resumed run would try to load. Same arguments, same file names as SB3's callback.

    :param save_freq: save checkpoints every ``save_freq`` calls of the callback
    :param save_path: folder the checkpoints are written to
    :param name_prefix: common prefix of the checkpoint files
    :param save_replay_buffer: also save the replay buffer
    :param save_vecnormalize: also save the ``VecNormalize`` statistics
    :param verbose: 2 prints each saved path
    """

    def _save(self, path: str, write: Callable[[str], object]) -> None:
        with atomic_path(path) as temporary:
            write(temporary)
        if self.verbose >= 2:
            print(f"Saving checkpoint to {path}")

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            # a file object: SB3 would append ".zip" to a temporary name that does not end in it
            def write_model(temporary: str) -> None:
                with open(temporary, "wb") as handle:
                    self.model.save(handle)

            self._save(self._checkpoint_path(extension="zip"), write_model)
            replay_buffer = getattr(self.model, "replay_buffer", None)
            if self.save_replay_buffer and replay_buffer is not None:

                def write_buffer(temporary: str) -> None:
                    with open(temporary, "wb") as handle:
                        self.model.save_replay_buffer(handle)  # type: ignore[attr-defined]

                self._save(self._checkpoint_path("replay_buffer_", extension="pkl"), write_buffer)
            vec_normalize = self.model.get_vec_normalize_env()
            if self.save_vecnormalize and vec_normalize is not None:
                self._save(self._checkpoint_path("vecnormalize_", extension="pkl"), vec_normalize.save)
        return True
