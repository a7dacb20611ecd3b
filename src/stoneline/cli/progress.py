"""Progress bars of the long commands: on a terminal only, and never with ``-q``."""

from __future__ import annotations

import sys

__all__ = ["run_progress", "stage_progress", "tile_progress"]


def stage_progress(names, quiet: bool, stream=None):
    """A stage callback that drives a progress bar on a terminal, and the bar.

    The bar goes to ``stream`` (default stderr) and only when it is a
    terminal and not ``quiet``.
    """
    from tqdm import tqdm

    stream = sys.stderr if stream is None else stream
    bar = tqdm(total=len(names), unit="stage", leave=False, file=stream, mininterval=0,
               disable=quiet or not stream.isatty(), bar_format="{desc:<10} {bar} {n_fmt}/{total_fmt} {elapsed}")
    seen = []

    def on_stage(name):
        if seen:
            bar.update(1)
        seen.append(name)
        bar.set_description_str(name)

    return on_stage, bar


def tile_progress(quiet: bool, stream=None):
    """A progress callback over the passes and tiles of a tiled run, and its bar (terminal only)."""
    from tqdm import tqdm

    stream = sys.stderr if stream is None else stream
    bar = tqdm(total=1, unit="tile", leave=False, file=stream, mininterval=0.2,
               disable=quiet or not stream.isatty(), bar_format="{desc:<16} {bar} {n_fmt}/{total_fmt} {elapsed}")

    def on_progress(stage, done, total):
        if bar.total != total:
            bar.reset(total=total)
        bar.n = done
        bar.set_description_str(stage)
        bar.refresh()

    return on_progress, bar


def run_progress(total: int, quiet: bool, stream=None):
    """A callback counting the runs of ``benchmark`` (each with its description), and its bar (terminal only)."""
    from tqdm import tqdm

    stream = sys.stderr if stream is None else stream
    bar = tqdm(total=total, unit="run", file=stream, disable=quiet or not stream.isatty())

    def on_run(description):
        bar.set_description_str(description)
        bar.update(1)

    return on_run, bar
