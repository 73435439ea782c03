"""``run_scene``: one scene in this process, with its outputs, progress lines and signal handling."""

from __future__ import annotations

from contextlib import contextmanager

from ibmflow.config.scene import BaseScene
from ibmflow.progress import ProgressPrinter
from ibmflow.simulation import Simulation


def run_scene(scene: BaseScene, threads: int | None = None, progress_every: int | None = None,
              stream=None, out_dir=None, rerun: str | None = None,
              restart=None) -> tuple[Simulation, dict]:
    """Run a scene with the outputs its ``output`` section asks for (written under ``out_dir``);
    ``rerun`` overrides the Rerun target, ``restart`` is a checkpoint to continue from."""
    from ibmflow.output.wiring import install_outputs

    sim = Simulation(scene, threads)
    if restart is not None:  # before the writers start: they pick up the files it left
        sim.restore(restart)
    every = scene.output.progress.every if progress_every is None else progress_every
    printer = None
    if every:
        printer = ProgressPrinter(stream, every)
        sim.add_callback(printer, 1, "progress")
    outputs = install_outputs(sim, scene.output, out_dir, rerun=rerun)
    ok = False
    if printer is not None:
        printer.arm()
    with _stop_on_signals(sim):
        try:
            summary = sim.run()
            ok = sim.interrupted is None
        finally:
            if printer is not None and printer._timer is not None:
                printer._timer.cancel()  # also when the run failed before its first step ended
            outputs.close(sim, ok)  # interrupted: the writers write out what they hold
    if sim.interrupted is not None:
        from ibmflow.output.wiring import save_interrupt_checkpoint

        summary["interrupted"] = sim.interrupted
        summary["checkpoint"] = str(save_interrupt_checkpoint(sim, out_dir))
    if printer is not None:
        printer.arm = None  # nothing after the run
        if printer._timer is not None:
            printer._timer.cancel()
        if printer.wrote and printer.tty:
            printer.stream.write("\n")
    return sim, summary


@contextmanager
def _stop_on_signals(sim: Simulation):
    """SIGINT and SIGTERM end the run after the step in progress (its state is whole); a second
    SIGINT stops it at once."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        name = signal.Signals(signum).name
        if sim.interrupted is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        sim.interrupted = name

    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
