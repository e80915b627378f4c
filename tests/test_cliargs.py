"""The command line's argument layer (vsynth.cliargs): one-line parser errors, negative
numbers as values, and the shared option types."""

import argparse

import pytest

from vsynth.cliargs import (
    MAX_SIGMA,
    ArgumentParser,
    UsageError,
    count,
    device_name,
    finite_float,
    output_dir,
    output_file,
    positive_float,
    seed,
)


def _parser():
    p = ArgumentParser(prog="tool")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("go")
    s.add_argument("-t", type=finite_float, nargs="+")
    s.add_argument("--n", type=count(10))
    return p


@pytest.mark.parametrize("value", ["-1", "-1e-3", "-.5", "-2E+3", "-1_000.5", "-0.", "-1e5"])
def test_negative_numbers_are_values(value):
    assert _parser().parse_args(["go", "-t", value, "0.5"]).t == [float(value), 0.5]


def test_errors_are_one_line_naming_the_option_and_help_remains(capsys):
    with pytest.raises(UsageError, match=r"^argument -t: expected a finite number, got '-inf' \(see tool go --help\)$"):
        _parser().parse_args(["go", "-t", "-inf"])
    with pytest.raises(UsageError, match=r"^argument --n: expected a whole number from 1 to 10, got '11'"):
        _parser().parse_args(["go", "--n", "11"])
    with pytest.raises(UsageError, match="unrecognized arguments: --x"):
        _parser().parse_args(["go", "--x"])
    with pytest.raises(SystemExit) as info:
        _parser().parse_args(["go", "--help"])
    assert info.value.code == 0 and capsys.readouterr().out.startswith("usage: tool go")


@pytest.mark.parametrize(("parse", "good", "bad"), [
    (count(5), {"1": 1, "5": 5, "+3": 3, " 2 ": 2}, ["0", "6", "-1", "2.0", "1e0", "x", ""]),
    (seed, {"0": 0, str(2**64 - 1): 2**64 - 1}, ["-1", "1.5", str(2**64), "0x10", "nan", ""]),
    (finite_float, {"-1e-3": -1e-3, "0": 0.0, "1_0": 10.0}, ["inf", "-inf", "nan", "x", "1e999", ""]),
    (positive_float(MAX_SIGMA), {"1": 1.0, "1000": 1000.0, "1e-9": 1e-9}, ["0", "-1", "1000.1", "inf", "nan"]),
    (device_name, {"cpu": "cpu", "cuda": "cuda", "cuda:1": "cuda:1"}, ["gpu", "cuda:", "CUDA", "cpu:0", ""]),
])  # fmt: skip
def test_option_types(parse, good, bad):
    for text, value in good.items():
        assert parse(text) == value
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError):
            parse(text)


def test_output_types_check_the_path_and_create_nothing(tmp_path):
    assert output_file(str(tmp_path / "o.npz")) == str(tmp_path / "o.npz")
    assert output_dir("a.csv")(str(tmp_path / "new" / "deeper")) == str(tmp_path / "new" / "deeper")
    (tmp_path / "f").write_text("x")
    for bad in ("", str(tmp_path), str(tmp_path / "missing" / "o.npz"), str(tmp_path / "f") + "/"):
        with pytest.raises(argparse.ArgumentTypeError):
            output_file(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="exists and is not a directory"):
        output_dir()(str(tmp_path / "f"))
    (tmp_path / "d" / "a.csv").mkdir(parents=True)
    with pytest.raises(argparse.ArgumentTypeError, match="a.csv exists and is not a regular file"):
        output_dir("a.csv")(str(tmp_path / "d"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "f"]
