import socket
import subprocess
import sys
from functools import partial

import numpy as np
import pytest
from conftest import free_port

import thrustalloc as ta
from thrustalloc.errors import OptionError, SchedulerError, ThrustAllocError
from thrustalloc.parallel import (
    ChunkRunner,
    imap_chunks,
    map_chunks,
    parse_positive_int,
    resolve_scheduler,
)


def square_sum(chunk):
    return int(np.sum(np.asarray(chunk) ** 2))


def scaled(context, chunk):
    return [context * c for c in chunk]


def boom(chunk):
    if chunk == 3:
        raise ValueError("chunk 3 is bad")
    return chunk


def test_in_process_map_keeps_chunk_order_and_draws_lazily():
    drawn = []

    def chunks():
        for i in range(10):
            drawn.append(i)
            yield [i, i + 1]

    it = imap_chunks(square_sum, chunks())
    assert drawn == []  # nothing drawn before iteration starts
    first = next(it)
    assert first == 1 and drawn == [0]
    rest = list(it)
    assert [first, *rest] == [i * i + (i + 1) ** 2 for i in range(10)]


def test_context_is_passed_first():
    assert map_chunks(scaled, [[1, 2], [3]], context=10) == [[10, 20], [30]]


def test_errors_of_the_work_propagate_in_process():
    with pytest.raises(ValueError, match="chunk 3"):
        map_chunks(boom, range(5))


@pytest.mark.parametrize(
    "bad", ["locl", "tcp://host", "http://x:1", "local:0", "local:x", 3.5, object()]
)
def test_bad_scheduler_text_is_an_option_error(bad):
    with pytest.raises(OptionError, match=r"^scheduler .*: expected |positive integer"):
        resolve_scheduler(bad)


def test_address_that_does_not_answer_fails_before_any_work():
    calls = []
    address = f"tcp://127.0.0.1:{free_port()}"
    with pytest.raises(SchedulerError, match="does not answer") as info:
        map_chunks(calls.append, range(3), scheduler=address)
    assert isinstance(info.value, ThrustAllocError) and isinstance(info.value, ConnectionError)
    assert calls == []


@pytest.mark.parametrize("bad", ["0", "-3", "2.5", "x", 0, -1, 2.0, True, None])
def test_positive_int_refuses_what_is_not_one(bad):
    with pytest.raises(OptionError, match="positive integer"):
        parse_positive_int(bad, "--chunk-size")


def test_positive_int_accepts_ints_and_digit_strings():
    assert parse_positive_int("20_000", "x") == 20000
    assert parse_positive_int(np.int64(7), "x") == 7


def test_import_parallel_does_not_import_dask():
    code = (
        "import sys, thrustalloc.parallel, thrustalloc.cli\n"
        "print('distributed' in sys.modules, 'dask' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_progress_bar_off_when_not_a_terminal(capsys):
    map_chunks(square_sum, [[1]] * 3, progress=None)
    assert capsys.readouterr().err == ""
    map_chunks(square_sum, [[1]] * 3, progress=True, desc="demo")
    assert "demo" in capsys.readouterr().err


@pytest.fixture(scope="module")
def local_runner():
    # with Dask's default dashboard port taken (another cluster on this machine), the
    # cluster must still start without a warning (warnings are errors in this suite)
    holder = socket.socket()
    try:
        holder.bind(("0.0.0.0", 8787))
        holder.listen()
    except OSError:
        pass  # already taken by someone else: the same situation
    try:
        with ChunkRunner("local:2") as runner:
            yield runner
    finally:
        holder.close()


def test_local_cluster_gives_the_in_process_answers_in_order(local_runner):
    chunks = [list(range(i, i + 5)) for i in range(0, 200, 5)]
    assert local_runner.workers == 2
    assert local_runner.map(square_sum, iter(chunks)) == map_chunks(square_sum, chunks)
    assert local_runner.map(partial(scaled, 3), chunks[:4]) == [
        [3 * c for c in ch] for ch in chunks[:4]
    ]
    assert local_runner.map(scaled, chunks[:3], context=2) == [
        [2 * c for c in ch] for ch in chunks[:3]
    ]
    with pytest.raises(ValueError, match="chunk 3"):
        local_runner.map(boom, range(6))


def test_a_context_is_sent_once_for_the_maps_that_share_it(local_runner):
    client = local_runner._client
    sent = []
    scatter = client.scatter

    def counted(data, **kwargs):
        sent.append(data)
        return scatter(data, **kwargs)

    client.scatter = counted
    try:
        table = np.arange(1000)
        for k in (1, 2, 3):  # three maps, one table: sent once
            assert (
                local_runner.map(scaled, [[k]], context=table)[0][0].tolist()
                == (k * table).tolist()
            )
        assert len(sent) == 1
        assert local_runner.map(scaled, [[1]], context=2) == [[2]]  # another: sent
        assert local_runner.map(scaled, [[1]], context=table)[0][0].tolist() == table.tolist()
        assert len(sent) == 3
        assert local_runner._shared._args  # kept for the next map
        with pytest.raises(ValueError, match="chunk 3"):  # a map that fails releases it
            local_runner.map(boom, range(6))
        assert local_runner._shared._args == ()
    finally:
        client.scatter = scatter


def test_a_running_cluster_by_address(local_runner):
    address = local_runner._client.scheduler.address
    assert map_chunks(square_sum, [[1, 2], [3]], scheduler=address) == [5, 9]


def test_a_worker_address_is_not_taken_for_a_scheduler(local_runner):
    worker = sorted(local_runner._client.scheduler_info()["workers"])[0]
    with pytest.raises(SchedulerError, match=r"is a Dask 'Worker', not a scheduler"):
        resolve_scheduler(worker)


def test_unordered_map_gives_every_result_once(local_runner):
    chunks = [list(range(i, i + 3)) for i in range(0, 60, 3)]
    got = list(local_runner.imap(square_sum, chunks, ordered=False))
    assert sorted(got) == sorted(map_chunks(square_sum, chunks))


# ----------------------------------------------------------------- studies on the cluster
def test_cdop_and_check_on_the_cluster_give_the_in_process_answers(local_runner, paper16):
    from thrustalloc.sweeps import iter_cdop_groups

    address = local_runner._client.scheduler.address
    sizes = [7, 8, 9]
    here = list(iter_cdop_groups(paper16, sizes, chunk=1500))
    there = list(iter_cdop_groups(paper16, sizes, chunk=1500, scheduler=local_runner._client))
    assert there == here
    ctrl = list(iter_cdop_groups(paper16, [8], controllable=True, chunk=4000, scheduler=address))
    assert ctrl == list(iter_cdop_groups(paper16, [8], controllable=True))
    a = ta.check_layout(paper16, com_axis="x", chunk=700)
    b = ta.check_layout(paper16, com_axis="x", chunk=700, scheduler=address)
    assert a.to_dict() == b.to_dict()


def test_cli_cdop_on_the_cluster(local_runner, capsys):
    from thrustalloc.cli import main

    address = local_runner._client.scheduler.address
    assert main(["cdop", "--format", "csv", "--quiet"]) == 0
    here = capsys.readouterr().out
    assert main(["cdop", "--format", "csv", "--scheduler", address, "--chunk-size", "999"]) == 0
    assert capsys.readouterr().out == here
