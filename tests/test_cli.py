"""The `imos` command line (imos_cli.py): the runtime's commands from service/cli.py, the others from
model_export and benchmarks, and a clear message, not a traceback, when what one needs is missing."""

from __future__ import annotations

import argparse
import sys

import pytest

import imos_cli
from service import cli as service_cli

RUNTIME = {"body", "serve", "generate", "openapi"}
MODEL_EXPORT = {"data", "train", "validate", "export", "export-text-encoder", "train-classifier", "evaluate", "evaluate-chains"}
BENCHMARKS = {"bench", "loadtest", "objects"}


def _commands(parser: argparse.ArgumentParser) -> set[str]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return set(sub.choices)


def test_imos_has_every_command_and_the_runtime_cli_only_its_own():
    assert _commands(imos_cli.build_parser()) == RUNTIME | MODEL_EXPORT | BENCHMARKS
    assert _commands(service_cli.build_parser()) == RUNTIME


@pytest.mark.parametrize("argv, module", [(["bench"], "benchmarks.runtime"), (["loadtest"], "benchmarks.loadtest"),
                                          (["objects", "bench"], "benchmarks.objects")])
def test_benchmark_commands_run_the_benchmarks_package(argv, module):
    args = imos_cli.build_parser().parse_args(argv)
    assert args.func.__module__ == module


def test_a_command_whose_package_is_missing_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "model_export.train", None)  # import fails: as without the train extra
    args = imos_cli.build_parser().parse_args(["train"])
    with pytest.raises(SystemExit) as e:
        args.func(args)
    assert "imos train" in str(e.value) and "pip install -c requirements.lock -e '.[train]'" in str(e.value)
    # the other commands are still there
    assert imos_cli.build_parser().parse_args(["serve", "--port", "1"]).port == 1


@pytest.mark.parametrize("argv", [["loadtest", "--seconds", "1"], ["bench", "--repeats", "1"]])
def test_http_benchmarks_without_httpx_name_the_extra_before_any_work(monkeypatch, argv):
    monkeypatch.setitem(sys.modules, "httpx", None)  # a runtime-only install has no httpx
    started = []
    import benchmarks.http_api
    import benchmarks.loadtest
    import benchmarks.runtime

    monkeypatch.setattr(benchmarks.loadtest, "run", lambda args: started.append(args))
    monkeypatch.setattr(benchmarks.runtime, "run_all", lambda *a, **k: started.append(a))
    args = imos_cli.build_parser().parse_args(argv)
    with pytest.raises(SystemExit) as e:
        args.func(args)
    assert "httpx" in str(e.value) and "pip install -c requirements.lock -e '.[test]'" in str(e.value)
    assert not started


def test_bench_without_its_http_part_needs_no_httpx(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "httpx", None)
    import benchmarks.runtime

    calls = []
    monkeypatch.setattr(benchmarks.runtime, "run_all", lambda *a, **k: calls.append(k) or {"rollout_ms_p50": 1.0})
    args = imos_cli.build_parser().parse_args(["bench", "--no-http", "--no-formats", "--json", "--repeats", "2",
                                                "--threads", "3"])
    assert args.func(args) == 0
    assert calls == [{"repeats": 2, "threads": 3, "generate": True, "optimizer": True, "http": False}]
    assert capsys.readouterr().out.strip() == '{"rollout_ms_p50": 1.0}'
