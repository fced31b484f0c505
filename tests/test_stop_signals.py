"""kuka_rl.stop_signals: a signal sets the event instead of raising where the main thread happens to be."""

import os
import signal
import threading

import pytest

from kuka_rl.stop_signals import stop_on_signals


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_sets_the_event_a_second_raises_and_the_old_handlers_come_back(sig):
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with stop_on_signals() as stop:
        os.kill(os.getpid(), sig)  # the handler runs before the next bytecode
        assert stop.is_set()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), sig)
    assert {s: signal.getsignal(s) for s in before} == before


def test_without_second_forces_every_signal_only_sets_the_event():
    stop = threading.Event()
    with stop_on_signals(stop, second_forces=False) as same:
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)
    assert same is stop and stop.is_set()


def test_off_the_main_thread_no_handler_is_set():
    seen, before = {}, signal.getsignal(signal.SIGINT)  # (SIG_IGN where a shell started the tests in the background)

    def body() -> None:
        with stop_on_signals() as stop:
            seen["handler"], seen["set"] = signal.getsignal(signal.SIGINT), stop.is_set()

    worker = threading.Thread(target=body)
    worker.start()
    worker.join()
    assert seen == {"handler": before, "set": False}
